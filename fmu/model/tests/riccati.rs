//! The Riccati solvers on the crane's own design model (docs/control-riccati.md), and against
//! scipy's `solve_continuous_are`, `solve_discrete_are` and `cont2discrete` on fixed problems
//! (tests/data/riccati: `problems.json` is written by `export_problems` below, the CSVs by
//! `make_reference.py` from it).

use std::path::{Path, PathBuf};

use crane_model::control::riccati::{
    care, care_residual, dare_residual, dlqr, lqr, try_zoh, zoh, RiccatiError,
};
use crane_model::{linear::plant, Model, Params};
use nalgebra::{DMatrix, DVector};

const LENGTHS: [f64; 5] = [2.0, 5.0, 8.0, 15.0, 25.0];
const DT: f64 = 0.01;

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/riccati")
}

/// The open loop in F_C at hanging length `l` as dense matrices.
fn crane(l: f64, airship_closed: bool) -> (DMatrix<f64>, DMatrix<f64>) {
    let model = Model::new(Params::default()).unwrap();
    let pl = plant(&model, &model.coefficients_at(l), airship_closed).unwrap();
    (
        DMatrix::from_column_slice(8, 8, pl.a.as_slice()),
        DMatrix::from_column_slice(8, 1, pl.b.as_slice()),
    )
}

/// Weights on y = (x_A, x_C, θ, δ, ẋ_A, ẋ_C, θ̇, δ̇): θ and x_C most, δ not at all; R = 1e-4 (N⁻²).
fn weights() -> (DMatrix<f64>, DMatrix<f64>) {
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[
        1.0, 10.0, 1000.0, 0.0, 1.0, 1.0, 100.0, 0.0,
    ]));
    (q, DMatrix::from_element(1, 1, 1e-4))
}

fn max_re(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn crane_lqr_at_every_length() {
    let (q, r) = weights();
    for l in LENGTHS {
        let (a, b) = crane(l, true);
        let d = lqr(&a, &b, &q, &r).unwrap_or_else(|e| panic!("l = {l}: {e}"));
        assert!(d.k.iter().chain(d.p.iter()).all(|v| v.is_finite()));
        assert_eq!(d.p, d.p.transpose());
        let res = care_residual(&a, &b, &q, &r, &d.p).unwrap();
        assert!(res <= 1e-12, "l = {l}: residual {res:e}");
        let abscissa = max_re(&(&a - &b * &d.k));
        assert!(abscissa < 0.0, "l = {l}: closed loop max Re λ = {abscissa}");

        let (ad, bd) = zoh(&a, &b, DT);
        let dd = dlqr(&ad, &bd, &q, &r).unwrap_or_else(|e| panic!("l = {l}: {e}"));
        let res = dare_residual(&ad, &bd, &q, &r, &dd.p).unwrap();
        assert!(res <= 1e-12, "l = {l}: discrete residual {res:e}");
        let radius = max_abs(&(&ad - &bd * &dd.k));
        assert!(radius < 1.0, "l = {l}: closed loop max |λ| = {radius}");
        // The sampled design is close to the continuous one at 100 Hz (5 % at 2 m, where the
        // modes are fastest).
        let dk = (&dd.k - &d.k).norm() / d.k.norm();
        assert!(dk < 0.1, "l = {l}: ‖K_d − K‖/‖K‖ = {dk}");
        println!(
            "l = {l:>4} m: max Re λ = {abscissa:.4}, max |λ_d| = {radius:.6}, ‖K_d − K‖/‖K‖ = {dk:.2e}"
        );
    }
}

/// F_C acts between airship and cuboid: without the airship's own PD law its rigid-body mode is
/// not stabilisable by F_C, and no gain may come out.
#[test]
fn crane_without_the_airship_law_is_refused() {
    let (q, r) = weights();
    for l in LENGTHS {
        let (a, b) = crane(l, false);
        assert_eq!(
            care(&a, &b, &q, &r),
            Err(RiccatiError::NotStabilisable),
            "l = {l}"
        );
        let (ad, bd) = zoh(&a, &b, DT);
        assert_eq!(
            dlqr(&ad, &bd, &q, &r),
            Err(RiccatiError::NotStabilisable),
            "l = {l}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// scipy reference data.

#[derive(serde::Serialize, serde::Deserialize)]
struct Problem {
    name: String,
    /// Row-major.
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    q: Vec<Vec<f64>>,
    r: Vec<Vec<f64>>,
    dt: f64,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_row_iterator(rows.len(), rows[0].len(), rows.iter().flatten().copied())
}

fn problems() -> Vec<Problem> {
    let (q, r) = weights();
    let mut out = Vec::new();
    for l in [15.0, 5.0] {
        let (a, b) = crane(l, true);
        out.push(Problem {
            name: format!("crane_{l}m"),
            a: rows(&a),
            b: rows(&b),
            q: rows(&q),
            r: rows(&r),
            dt: DT,
        });
    }
    // A small generic one: unstable, two inputs, full Q and R.
    out.push(Problem {
        name: "small3".into(),
        a: vec![
            vec![0.3, 1.0, -0.2],
            vec![-0.5, 0.1, 2.0],
            vec![0.0, -1.5, -0.4],
        ],
        b: vec![vec![1.0, 0.0], vec![0.3, -0.7], vec![0.0, 2.0]],
        q: vec![
            vec![2.0, 0.5, 0.0],
            vec![0.5, 1.0, 0.25],
            vec![0.0, 0.25, 0.5],
        ],
        r: vec![vec![1.0, 0.2], vec![0.2, 0.5]],
        dt: 0.1,
    });
    out
}

/// Writes tests/data/riccati/problems.json (run when the model's defaults change, then
/// `make_reference.py`): `cargo test -p crane-model --test riccati -- --ignored export_problems`.
#[test]
#[ignore]
fn export_problems() {
    let json = serde_json::to_string_pretty(&problems()).unwrap();
    std::fs::write(data().join("problems.json"), json + "\n").unwrap();
}

fn committed() -> Vec<Problem> {
    serde_json::from_str(&std::fs::read_to_string(data().join("problems.json")).unwrap()).unwrap()
}

fn csv(name: &str) -> DMatrix<f64> {
    let text = std::fs::read_to_string(data().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect();
    matrix(&rows)
}

/// The committed problems are still the model's (otherwise regenerate, see `export_problems`).
#[test]
fn committed_problems_are_the_models() {
    for (now, then) in problems().iter().zip(committed().iter()) {
        assert_eq!(now.name, then.name);
        for (x, y) in [
            (&now.a, &then.a),
            (&now.b, &then.b),
            (&now.q, &then.q),
            (&now.r, &then.r),
        ] {
            let (x, y) = (matrix(x), matrix(y));
            assert!((&x - &y).norm() <= 1e-14 * y.norm(), "{}", now.name);
        }
    }
}

/// max_ij |X − Y|_ij / √(Y_ii Y_jj): relative in every coordinate, whatever the states' scales
/// (P ≥ 0 bounds |P_ij| by √(P_ii P_jj)).
fn scaled_difference(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..y.nrows() {
        for j in 0..y.ncols() {
            let s = (y[(i, i)] * y[(j, j)]).sqrt();
            if s > 0.0 {
                worst = worst.max((x[(i, j)] - y[(i, j)]).abs() / s);
            }
        }
    }
    worst
}

/// max_j |K − K_ref|_j / ‖K_ref‖ weighted per state by √P_jj: the gain error as it shows in
/// u = −Kx for states of unit cost.
fn gain_difference(k: &DMatrix<f64>, k_ref: &DMatrix<f64>, p_ref: &DMatrix<f64>) -> f64 {
    let w = |m: &DMatrix<f64>| {
        DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| {
            let s = p_ref[(j, j)].sqrt();
            if s > 0.0 {
                m[(i, j)] / s
            } else {
                0.0
            }
        })
    };
    let (kw, rw) = (w(k), w(k_ref));
    (&kw - &rw).amax() / rw.amax()
}

fn rel(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    (x - y).norm() / y.norm()
}

#[test]
fn matches_scipy() {
    for pr in committed() {
        let n = &pr.name;
        let (a, b, q, r) = (matrix(&pr.a), matrix(&pr.b), matrix(&pr.q), matrix(&pr.r));

        let c = lqr(&a, &b, &q, &r).unwrap_or_else(|e| panic!("{n}: {e}"));
        let (p_ref, k_ref) = (
            csv(&format!("{n}.care_p.csv")),
            csv(&format!("{n}.care_k.csv")),
        );
        let (dp, dk, fp) = (
            scaled_difference(&c.p, &p_ref),
            gain_difference(&c.k, &k_ref, &p_ref),
            rel(&c.p, &p_ref),
        );
        let ours = care_residual(&a, &b, &q, &r, &c.p).unwrap();
        let theirs = care_residual(&a, &b, &q, &r, &p_ref).unwrap();
        println!(
            "{n} CARE: P scaled {dp:.1e} (Frobenius {fp:.1e}), K {dk:.1e}, \
             residual ours {ours:.1e} scipy {theirs:.1e}"
        );
        assert!(dp <= 1e-8 && fp <= 1e-8 && dk <= 1e-8, "{n}");

        let (ad, bd) = try_zoh(&a, &b, pr.dt).unwrap();
        let (ad_ref, bd_ref) = (
            csv(&format!("{n}.zoh_ad.csv")),
            csv(&format!("{n}.zoh_bd.csv")),
        );
        let (ea, eb) = (rel(&ad, &ad_ref), rel(&bd, &bd_ref));
        println!("{n} ZOH: Ad {ea:.1e}, Bd {eb:.1e}");
        assert!(ea <= 1e-13 && eb <= 1e-13, "{n}");

        // On scipy's Ad, Bd, so that only the DARE solvers are compared.
        let d = dlqr(&ad_ref, &bd_ref, &q, &r).unwrap_or_else(|e| panic!("{n}: {e}"));
        let (p_ref, k_ref) = (
            csv(&format!("{n}.dare_p.csv")),
            csv(&format!("{n}.dare_k.csv")),
        );
        let (dp, dk, fp) = (
            scaled_difference(&d.p, &p_ref),
            gain_difference(&d.k, &k_ref, &p_ref),
            rel(&d.p, &p_ref),
        );
        let ours = dare_residual(&ad_ref, &bd_ref, &q, &r, &d.p).unwrap();
        let theirs = dare_residual(&ad_ref, &bd_ref, &q, &r, &p_ref).unwrap();
        println!(
            "{n} DARE: P scaled {dp:.1e} (Frobenius {fp:.1e}), K {dk:.1e}, \
             residual ours {ours:.1e} scipy {theirs:.1e}"
        );
        assert!(dp <= 1e-8 && fp <= 1e-8 && dk <= 1e-8, "{n}");
    }
}

/// Not a timing assertion: `cargo test --release -p crane-model --test riccati -- --ignored
/// --nocapture time_crane_lqr` prints the cost of one design.
#[test]
#[ignore]
fn time_crane_lqr() {
    let (q, r) = weights();
    let (a, b) = crane(15.0, true);
    let runs = 200;
    let start = std::time::Instant::now();
    for _ in 0..runs {
        std::hint::black_box(lqr(&a, &b, &q, &r).unwrap());
    }
    let c = start.elapsed() / runs;
    let (ad, bd) = zoh(&a, &b, DT);
    let start = std::time::Instant::now();
    for _ in 0..runs {
        std::hint::black_box(dlqr(&ad, &bd, &q, &r).unwrap());
    }
    let d = start.elapsed() / runs;
    let start = std::time::Instant::now();
    for _ in 0..runs {
        std::hint::black_box(zoh(&a, &b, DT));
    }
    let z = start.elapsed() / runs;
    println!("crane 8×8 at 15 m: lqr {c:?}, dlqr {d:?}, zoh {z:?} (mean of {runs})");
}
