//! Properties of the crane kinematics and tension distribution beyond the reference poses:
//! finite differences of J and J̇, solutions that solve, and the workspace fractions of
//! CDPM.md §6 (G1 and Table 2 as printed).

use crane_fmu::model::cdpm::kinematics::rotation;
use crane_fmu::model::cdpm::{
    distribute, external_wrench, is_feasible, kinematics, Geometry, Method, TensionResult,
};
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
        assert!(err < 1e-5, "t={t}: |dJ/dt - Jdot| = {err}");
    }
}

#[test]
fn every_method_that_reports_ok_solves_the_wrench_within_bounds() {
    let g = Geometry::default();
    let mut seed = 11;
    let mut ok = [0usize; 4];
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
        for (m, method) in Method::ALL.into_iter().enumerate() {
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
            if is_feasible(&k.wrench, &w_req, g.t_min, g.t_max) {
                assert_ne!(
                    status, 1,
                    "{method:?}: infeasible reported at a feasible pose"
                );
            } else {
                assert_eq!(
                    status, 1,
                    "{method:?}: a solution reported at an infeasible pose"
                );
            }
        }
    }
    // The exact methods succeed wherever anything does; the closed forms less often.
    assert!(
        ok[2] == ok[3] && ok[2] >= ok[1] && ok[1] >= ok[0] && ok[0] > 0,
        "{ok:?}"
    );
}

/// (feasible, total) on the §6 base grid at R = I with m_T = 90 kg.
fn workspace(g: &Geometry) -> (usize, usize) {
    let points = crane_fmu::model::cdpm::workspace::workspace(g, &Default::default(), 90.0, 9.81);
    (points.iter().filter(|p| p.feasible).count(), points.len())
}

#[test]
fn wrench_feasible_workspace_of_g1_and_of_table_2_as_printed() {
    assert_eq!(workspace(&Geometry::default()), (4614, 4617));
    let points = crane_fmu::model::cdpm::workspace::workspace(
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
    // Table 2 as printed: a_1,z negative (T1) and b_8 = b_7 (T2).
    let mut printed = Geometry::default();
    printed.frame[0][2] = -5.468;
    printed.platform[7] = [0.499, 0.260, 0.549];
    let (f, t) = workspace(&printed);
    assert!(((f as f64 / t as f64) - 0.1980).abs() < 5e-5, "{f}/{t}");
}
