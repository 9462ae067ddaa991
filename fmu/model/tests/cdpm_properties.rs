//! Properties of the crane kinematics and tension distribution beyond the reference poses:
//! finite differences of J and J̇, solutions that solve, and the workspace fractions of
//! docs/crane-equations.md §6 (G1 and Table 2 as printed).

use crane_model::cdpm::kinematics::rotation;
use crane_model::cdpm::{
    distribute, external_wrench, is_feasible, kinematics, Geometry, Method, TensionResult,
    TensionStatus,
};
use crane_model::Enumerated;
use nalgebra::{Matrix3, Vector3, Vector6};

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// A smooth pose trajectory: p(t) and R(t) = Rz Ry Rx of rpy(t), with the F0 angular velocity
/// obtained from Ṙ Rᵀ by central differences of R.
fn pose(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let p = Vector3::new(
        1.5 * (0.7 * t).sin(),
        -1.0 + 0.8 * (0.5 * t).cos(),
        2.5 + 0.4 * (0.9 * t).sin(),
    );
    let rpy = Vector3::new(
        0.05 * (1.1 * t).sin(),
        -0.04 * (0.6 * t).cos(),
        0.2 * (0.4 * t).sin(),
    );
    (p, rpy)
}

fn twist_at(t: f64, h: f64) -> Vector6<f64> {
    let (p1, a1) = pose(t + h);
    let (p0, a0) = pose(t - h);
    let v = (p1 - p0) / (2.0 * h);
    let r_dot: Matrix3<f64> = (rotation(&a1) - rotation(&a0)) / (2.0 * h);
    let w = r_dot * rotation(&pose(t).1).transpose();
    // The skew part [ω]× of Ṙ Rᵀ.
    Vector6::new(
        v.x,
        v.y,
        v.z,
        0.5 * (w[(2, 1)] - w[(1, 2)]),
        0.5 * (w[(0, 2)] - w[(2, 0)]),
        0.5 * (w[(1, 0)] - w[(0, 1)]),
    )
}

#[test]
fn finite_differences_of_length_and_jacobian_agree_along_a_smooth_trajectory() {
    let g = Geometry::default();
    let h = 1e-5;
    for step in 0..20 {
        let t = 0.37 * step as f64;
        let u = twist_at(t, 1e-6);
        let k = |s: f64| {
            let (p, rpy) = pose(s);
            kinematics(&g, &p, &rpy, &u, &Vector6::zeros()).unwrap()
        };
        let (k0, kp, km) = (k(t), k(t + h), k(t - h));
        for i in 0..8 {
            // l̇ = J u.
            let l_dot = (kp.length[i] - km.length[i]) / (2.0 * h);
            let ju: f64 = (0..6).map(|c| k0.jacobian[(i, c)] * u[c]).sum();
            assert!(
                (l_dot - ju).abs() < 1e-6,
                "t={t} cable {i}: {l_dot} vs {ju}"
            );
        }
        // J̇ u from the kinematics (with the true twist at t) against dJ/dt · u by differences.
        let (p, rpy) = pose(t);
        let kd = kinematics(&g, &p, &rpy, &twist_at(t, 1e-6), &Vector6::zeros()).unwrap();
        let dj = (kp.jacobian - km.jacobian) / (2.0 * h);
        let err = (dj - kd.jacobian_dot).abs().max();
        assert!(err < 1e-8, "t={t}: |dJ/dt - Jdot| = {err}");
        // q̈ = J u̇ + J̇ u (drum radius 1) against the second difference of l(t).
        let acc = (twist_at(t + 1e-4, 1e-6) - twist_at(t - 1e-4, 1e-6)) / 2e-4;
        let ka = kinematics(&g, &p, &rpy, &twist_at(t, 1e-6), &acc).unwrap();
        let hh = 1e-3;
        let l = |s: f64| {
            let (p, rpy) = pose(s);
            kinematics(&g, &p, &rpy, &u, &Vector6::zeros())
                .unwrap()
                .length
        };
        let (lp, l0, lm) = (l(t + hh), l(t), l(t - hh));
        for i in 0..8 {
            let l_ddot = (lp[i] - 2.0 * l0[i] + lm[i]) / (hh * hh);
            assert!(
                (l_ddot - ka.q_ddot[i]).abs() < 1e-5,
                "t={t} cable {i}: {l_ddot} vs {}",
                ka.q_ddot[i]
            );
        }
    }
}

/// Feasibility by exhaustive search, independent of the library's polygon: the solutions of
/// W t = w are t = t_p + N λ (t_p = W⁺w, N the 8×2 null-space basis from an SVD), and the box
/// t_min ≤ t ≤ t_max is 16 half-planes in λ. A non-empty bounded polygon has a vertex where two
/// of their lines cross, so it is feasible iff one of the 120 crossings satisfies all 16 (to
/// rounding: a crossing is on two of the lines, so its worst slack is at most 0). `None` when
/// the best crossing misses by 1e-7 to 1e-4 N (too close to the boundary to call).
fn feasible_by_vertices(
    w: &nalgebra::SMatrix<f64, 6, 8>,
    w_req: &Vector6<f64>,
    t_min: f64,
    t_max: f64,
) -> Option<bool> {
    let svd = nalgebra::DMatrix::from_fn(8, 8, |r, c| if r < 6 { w[(r, c)] } else { 0.0 })
        .svd(true, true);
    // Rows 6, 7 of the padded matrix are zero: its two smallest singular vectors span ker W.
    let v_t = svd.v_t.unwrap();
    let mut order: Vec<usize> = (0..8).collect();
    order.sort_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]));
    let n: Vec<nalgebra::DVector<f64>> =
        order[..2].iter().map(|&i| v_t.row(i).transpose()).collect();
    let wd = nalgebra::DMatrix::from_fn(6, 8, |r, c| w[(r, c)]);
    let gram = (&wd * wd.transpose()).cholesky().unwrap();
    let t_p = wd.transpose() * gram.solve(&nalgebra::DVector::from_column_slice(w_req.as_slice()));
    // Half-planes a·λ ≤ c: t_p,i + N_i λ ≤ t_max and −(t_p,i + N_i λ) ≤ −t_min.
    let mut planes = Vec::new();
    for i in 0..8 {
        let a = [n[0][i], n[1][i]];
        planes.push((a, t_max - t_p[i]));
        planes.push(([-a[0], -a[1]], t_p[i] - t_min));
    }
    let mut best = f64::NEG_INFINITY; // the best crossing's worst slack
    for (i, (a, c)) in planes.iter().enumerate() {
        for (b, d) in &planes[i + 1..] {
            let det = a[0] * b[1] - a[1] * b[0];
            if det.abs() < 1e-12 {
                continue;
            }
            let l = [(c * b[1] - d * a[1]) / det, (a[0] * d - b[0] * c) / det];
            let worst = planes
                .iter()
                .map(|(e, f)| f - (e[0] * l[0] + e[1] * l[1]))
                .fold(f64::INFINITY, f64::min);
            best = best.max(worst);
        }
    }
    if best > -1e-7 {
        Some(true)
    } else if best < -1e-4 {
        Some(false)
    } else {
        None
    }
}

#[test]
fn every_method_that_reports_ok_solves_the_wrench_within_bounds() {
    let g = Geometry::default();
    let mut seed = 11;
    let mut ok = [0usize; 4];
    let mut decided = [0usize; 2]; // poses the oracle found infeasible, feasible
    for _ in 0..300 {
        let p = Vector3::new(
            5.0 * lcg(&mut seed),
            3.5 * lcg(&mut seed),
            2.5 + 1.5 * lcg(&mut seed),
        );
        let rpy = Vector3::new(
            0.05 * lcg(&mut seed),
            0.05 * lcg(&mut seed),
            0.2 * lcg(&mut seed),
        );
        let twist = Vector6::from_fn(|_, _| 0.3 * lcg(&mut seed));
        let acc = Vector6::from_fn(|_, _| 0.5 * lcg(&mut seed));
        let k = kinematics(&g, &p, &rpy, &twist, &acc).unwrap();
        let w_req = -external_wrench(&g, 90.0, 9.81, &k.rotation, &twist, &acc, &Vector3::zeros());
        // An oracle that shares no code with `is_feasible` (its polygon clipping) decides the
        // pose, also under upper limits low enough to make some poses infeasible.
        for t_max in [g.t_max, 400.0, 250.0, 180.0] {
            if let Some(oracle) = feasible_by_vertices(&k.wrench, &w_req, g.t_min, t_max) {
                let feasible = is_feasible(&k.wrench, &w_req, g.t_min, t_max);
                assert_eq!(
                    feasible, oracle,
                    "is_feasible against the vertex search, t_max {t_max}"
                );
                decided[usize::from(oracle)] += 1;
            }
        }
        for (m, method) in Method::ALL.iter().copied().enumerate() {
            match distribute(&k.wrench, &w_req, g.t_min, g.t_max, method) {
                TensionResult::Ok { t, .. } => {
                    ok[m] += 1;
                    let res = k.wrench * nalgebra::SVector::<f64, 8>::from(t) - w_req;
                    assert!(
                        res.norm() <= 1e-9 * w_req.norm(),
                        "{method:?}: residual {}",
                        res.norm()
                    );
                    assert!(
                        t.iter()
                            .all(|x| *x >= g.t_min - 1e-6 && *x <= g.t_max + 1e-6),
                        "{method:?}: {t:?}"
                    );
                }
                TensionResult::MethodFailed { .. } | TensionResult::Infeasible { .. } => {}
                other => panic!("{method:?}: {other:?} at a regular pose"),
            }
            let status = distribute(&k.wrench, &w_req, g.t_min, g.t_max, method).status();
            let feasible = is_feasible(&k.wrench, &w_req, g.t_min, g.t_max);
            if feasible {
                assert_ne!(
                    status,
                    TensionStatus::Infeasible,
                    "{method:?}: infeasible reported at a feasible pose"
                );
            } else {
                assert_eq!(
                    status,
                    TensionStatus::Infeasible,
                    "{method:?}: a solution reported at an infeasible pose"
                );
            }
        }
    }
    // Both answers occur, each many times.
    println!(
        "vertex search: {} infeasible, {} feasible",
        decided[0], decided[1]
    );
    assert!(decided[0] >= 50 && decided[1] >= 50, "{decided:?}");
    // The exact methods succeed wherever anything does; the closed forms less often.
    assert!(
        ok[2] == ok[3] && ok[2] >= ok[1] && ok[1] >= ok[0] && ok[0] > 0,
        "{ok:?}"
    );
}

/// (feasible, total) on the §6 base grid at R = I with m_T = 90 kg.
fn workspace(g: &Geometry) -> (usize, usize) {
    let points = crane_model::cdpm::workspace::workspace(g, &Default::default(), 90.0, 9.81);
    (points.iter().filter(|p| p.feasible).count(), points.len())
}

#[test]
fn wrench_feasible_workspace_of_g1_and_of_table_2_as_printed() {
    assert_eq!(workspace(&Geometry::default()), (4614, 4617));
    let points = crane_model::cdpm::workspace::workspace(
        &Geometry::default(),
        &Default::default(),
        90.0,
        9.81,
    );
    let infeasible: Vec<[f64; 3]> = points.iter().filter(|p| !p.feasible).map(|p| p.p).collect();
    assert_eq!(
        infeasible,
        vec![[6.5, 4.5, 0.5], [6.5, 4.5, 1.0], [6.5, 4.5, 1.5]]
    );
    assert!(points
        .iter()
        .filter(|p| p.feasible)
        .all(|p| p.margin >= 0.0));
    assert_eq!(workspace(&Geometry::g2()), (4617, 4617));
    let (f, t) = workspace(&Geometry::as_printed());
    assert!(((f as f64 / t as f64) - 0.1980).abs() < 5e-5, "{f}/{t}");
}

/// Optimality of the bounded least-squares fallback (KKT): with r = W t − w_req and g = Wᵀ r,
/// g_i ≥ 0 where t_i = t_min, g_i ≤ 0 where t_i = t_max, g_i = 0 where t_i is free.
fn assert_kkt(
    w: &crane_model::cdpm::kinematics::WrenchMatrix,
    t: &[f64; 8],
    residual: &[f64; 6],
    t_min: f64,
    t_max: f64,
) {
    let r = Vector6::from_column_slice(residual);
    let g = w.transpose() * r;
    let scale = r.norm() * w.norm();
    for i in 0..8 {
        let tol = 1e-9 * scale.max(1.0);
        if (t[i] - t_min).abs() < 1e-9 {
            assert!(g[i] >= -tol, "cable {i} at t_min: gradient {}", g[i]);
        } else if (t[i] - t_max).abs() < 1e-9 {
            assert!(g[i] <= tol, "cable {i} at t_max: gradient {}", g[i]);
        } else {
            assert!(g[i].abs() <= tol, "free cable {i}: gradient {}", g[i]);
        }
    }
}

/// The exhaustive oracle: every active set (each cable at t_min, at t_max or free: 3⁸ small
/// least-squares problems); the smallest residual over the box.
fn exhaustive_residual(
    w: &crane_model::cdpm::kinematics::WrenchMatrix,
    w_req: &Vector6<f64>,
    t_min: f64,
    t_max: f64,
) -> f64 {
    use nalgebra::{DMatrix, DVector};
    let wd = DMatrix::from_fn(6, 8, |r, c| w[(r, c)]);
    let target = DVector::from_column_slice(w_req.as_slice());
    let mut best = f64::INFINITY;
    for code in 0..3usize.pow(8) {
        let (mut t, mut free, mut c) = ([0.0; 8], Vec::new(), code);
        for (i, ti) in t.iter_mut().enumerate() {
            match c % 3 {
                0 => *ti = t_min,
                1 => *ti = t_max,
                _ => free.push(i),
            }
            c /= 3;
        }
        let mut rhs = target.clone();
        for (i, ti) in t.iter().enumerate().filter(|(i, _)| !free.contains(i)) {
            rhs -= wd.column(i) * *ti;
        }
        if !free.is_empty() {
            let Ok(x) = wd
                .select_columns(free.iter())
                .svd(true, true)
                .solve(&rhs, 1e-12)
            else {
                continue;
            };
            if !x.iter().all(|v| *v >= t_min - 1e-9 && *v <= t_max + 1e-9) {
                continue;
            }
            for (k, &i) in free.iter().enumerate() {
                t[i] = x[k];
            }
        }
        best = best.min((&wd * DVector::from_column_slice(&t) - &target).norm());
    }
    best
}

#[test]
fn hard_poses_fail_the_closed_forms_or_are_infeasible_and_get_an_optimal_fallback() {
    let g = Geometry::default();
    let mut seed = 5;
    let (mut infeasible, mut failed) = (0, 0);
    for _ in 0..120 {
        let p = Vector3::new(
            6.5 * lcg(&mut seed),
            4.5 * lcg(&mut seed),
            2.5 + 2.0 * lcg(&mut seed),
        );
        let rpy = Vector3::new(
            0.2 * lcg(&mut seed),
            0.2 * lcg(&mut seed),
            0.5 * lcg(&mut seed),
        );
        let acc = Vector6::new(
            4.0 * lcg(&mut seed),
            4.0 * lcg(&mut seed),
            2.0 * lcg(&mut seed),
            0.0,
            0.0,
            0.0,
        );
        let k = kinematics(&g, &p, &rpy, &Vector6::zeros(), &acc).unwrap();
        let w_req = -external_wrench(
            &g,
            90.0,
            9.81,
            &k.rotation,
            &Vector6::zeros(),
            &acc,
            &Vector3::zeros(),
        );
        for &method in Method::ALL {
            match distribute(&k.wrench, &w_req, g.t_min, g.t_max, method) {
                TensionResult::Infeasible { fallback, residual } => {
                    infeasible += 1;
                    assert!(!is_feasible(&k.wrench, &w_req, g.t_min, g.t_max));
                    assert!(fallback.iter().all(|t| *t >= g.t_min && *t <= g.t_max));
                    let r = k.wrench * nalgebra::SVector::<f64, 8>::from(fallback) - w_req;
                    assert!((0..6).all(|i| (r[i] - residual[i]).abs() <= 1e-9 * (1.0 + r.norm())));
                    assert!(r.norm() > 1e-6, "an infeasible pose has a residual");
                    assert_kkt(&k.wrench, &fallback, &residual, g.t_min, g.t_max);
                    if method == Method::Barycentric {
                        let oracle = exhaustive_residual(&k.wrench, &w_req, g.t_min, g.t_max);
                        assert!(
                            (r.norm() - oracle).abs() <= 1e-9 * oracle,
                            "BVLS {} vs exhaustive {oracle}",
                            r.norm()
                        );
                    }
                }
                TensionResult::MethodFailed { .. } => {
                    failed += 1;
                    assert!(matches!(
                        method,
                        Method::ClosedForm | Method::ImprovedClosedForm
                    ));
                    assert!(is_feasible(&k.wrench, &w_req, g.t_min, g.t_max));
                }
                TensionResult::Ok { t, .. } => {
                    assert!(
                        t.iter()
                            .all(|x| *x >= g.t_min - 1e-6 && *x <= g.t_max + 1e-6),
                        "{method:?}"
                    );
                }
                other => panic!("{other:?}"),
            }
        }
    }
    assert!(
        infeasible > 20 && failed > 20,
        "infeasible {infeasible}, method failed {failed}"
    );
}

/// A demand the cables cannot carry even at t_max (the cuboid made 20 times heavier, 1800 kg, and
/// accelerated): the fallback puts cables at t_max, not only at t_min, and is still the box's
/// least-squares optimum by the exhaustive oracle (1e-9) with its KKT conditions; the poses
/// above never bind t_max, so the fallback's upper-bound steps were met nowhere else.
#[test]
fn a_demand_beyond_t_max_gets_cables_at_t_max_and_the_optimal_fallback() {
    let g = Geometry::default();
    let mut seed = 9;
    let mut at_max = 0;
    for _ in 0..8 {
        let p = Vector3::new(
            3.0 * lcg(&mut seed),
            2.0 * lcg(&mut seed),
            2.5 + lcg(&mut seed),
        );
        let acc = Vector6::new(
            3.0 * lcg(&mut seed),
            3.0 * lcg(&mut seed),
            1.0,
            0.0,
            0.0,
            0.0,
        );
        let k = kinematics(&g, &p, &Vector3::zeros(), &Vector6::zeros(), &acc).unwrap();
        let w_req = -external_wrench(
            &g,
            1800.0,
            9.81,
            &k.rotation,
            &Vector6::zeros(),
            &acc,
            &Vector3::zeros(),
        );
        let TensionResult::Infeasible { fallback, residual } =
            distribute(&k.wrench, &w_req, g.t_min, g.t_max, Method::Barycentric)
        else {
            panic!("1800 kg must be beyond the cables at {p:?}");
        };
        at_max += fallback.iter().filter(|t| **t == g.t_max).count();
        assert!(fallback.iter().all(|t| *t >= g.t_min && *t <= g.t_max));
        assert_kkt(&k.wrench, &fallback, &residual, g.t_min, g.t_max);
        let r = k.wrench * nalgebra::SVector::<f64, 8>::from(fallback) - w_req;
        let oracle = exhaustive_residual(&k.wrench, &w_req, g.t_min, g.t_max);
        assert!(
            (r.norm() - oracle).abs() <= 1e-9 * oracle,
            "BVLS {} vs exhaustive {oracle}",
            r.norm()
        );
    }
    assert!(at_max >= 8, "cables at t_max: {at_max}");
}

/// Near the edge of the feasible set Λ is a thin sliver: the exact methods must still return
/// tensions within the bounds (a centroid computed from raw coordinates once did not).
#[test]
fn at_the_feasibility_edge_the_exact_methods_stay_within_bounds() {
    let g = Geometry::default();
    let z = Vector6::zeros();
    for p in [
        [0.0, 0.0, 2.5],
        [4.0, 2.0, 1.0],
        [-5.0, -3.0, 3.5],
        [2.0, -3.5, 0.8],
    ] {
        let k = kinematics(&g, &Vector3::from(p), &Vector3::zeros(), &z, &z).unwrap();
        let w = |fx: f64| Vector6::new(fx, 0.0, 882.9, 0.0, 0.0, 0.0);
        // Bisect the horizontal force at which the static distribution stops existing.
        let (mut lo, mut hi) = (0.0, 5000.0);
        assert!(
            is_feasible(&k.wrench, &w(lo), g.t_min, g.t_max)
                && !is_feasible(&k.wrench, &w(hi), g.t_min, g.t_max)
        );
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if is_feasible(&k.wrench, &w(mid), g.t_min, g.t_max) {
                lo = mid
            } else {
                hi = mid
            }
        }
        for fx in [lo, lo * (1.0 - 1e-12), lo * (1.0 - 1e-9), lo * (1.0 - 1e-6)] {
            for method in [Method::MinimumNorm, Method::Barycentric] {
                if let TensionResult::Ok { t, .. } =
                    distribute(&k.wrench, &w(fx), g.t_min, g.t_max, method)
                {
                    let worst = t
                        .iter()
                        .map(|x| (g.t_min - x).max(x - g.t_max))
                        .fold(f64::MIN, f64::max);
                    assert!(
                        worst <= 1e-6,
                        "{p:?} F_x {fx} {method:?}: bound violated by {worst}"
                    );
                }
            }
        }
    }
}

#[test]
fn closed_form_success_counts_on_the_grid_match_the_spec() {
    for (g, cf, icf) in [
        (Geometry::default(), 3038, 4608),
        (Geometry::g2(), 2461, 4617),
    ] {
        let grid = crane_model::cdpm::workspace::Grid::default();
        let (mut n_cf, mut n_icf) = (0, 0);
        for z in grid.axis(2) {
            for y in grid.axis(1) {
                for x in grid.axis(0) {
                    let zero = Vector6::zeros();
                    let k = kinematics(&g, &Vector3::new(x, y, z), &Vector3::zeros(), &zero, &zero)
                        .unwrap();
                    let w_req = -external_wrench(
                        &g,
                        90.0,
                        9.81,
                        &k.rotation,
                        &zero,
                        &zero,
                        &Vector3::zeros(),
                    );
                    n_cf += (distribute(&k.wrench, &w_req, g.t_min, g.t_max, Method::ClosedForm)
                        .status()
                        == TensionStatus::Ok) as usize;
                    n_icf += (distribute(
                        &k.wrench,
                        &w_req,
                        g.t_min,
                        g.t_max,
                        Method::ImprovedClosedForm,
                    )
                    .status()
                        == TensionStatus::Ok) as usize;
                }
            }
        }
        assert_eq!((n_cf, n_icf), (cf, icf), "docs/crane-equations.md §6 table");
    }
}
