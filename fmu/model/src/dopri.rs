//! The Dormand–Prince 5(4) tableau (docs/solver.md), for a state of any dimension: the planar
//! simulation's adaptive stepper and the spatial one's fixed step both take their steps here, so
//! the coefficients exist once.

use nalgebra::SVector;

/// One step of size h from y, whose derivative k1 the caller has (FSAL: the previous step's
/// last stage); `f(dt, y)` is the derivative at t + dt. Returns the 5th-order solution and the
/// stages k1 … k6.
pub fn step<const N: usize, E>(
    y: &SVector<f64, N>,
    k1: &SVector<f64, N>,
    h: f64,
    mut f: impl FnMut(f64, SVector<f64, N>) -> Result<SVector<f64, N>, E>,
) -> Result<(SVector<f64, N>, [SVector<f64, N>; 6]), E> {
    let k1 = *k1;
    let k2 = f(h / 5.0, y + k1 * (h / 5.0))?;
    let k3 = f(0.3 * h, y + (k1 * (3.0 / 40.0) + k2 * (9.0 / 40.0)) * h)?;
    let k4 = f(
        0.8 * h,
        y + (k1 * (44.0 / 45.0) + k2 * (-56.0 / 15.0) + k3 * (32.0 / 9.0)) * h,
    )?;
    let k5 = f(
        8.0 / 9.0 * h,
        y + (k1 * (19372.0 / 6561.0)
            + k2 * (-25360.0 / 2187.0)
            + k3 * (64448.0 / 6561.0)
            + k4 * (-212.0 / 729.0))
            * h,
    )?;
    let k6 = f(
        h,
        y + (k1 * (9017.0 / 3168.0)
            + k2 * (-355.0 / 33.0)
            + k3 * (46732.0 / 5247.0)
            + k4 * (49.0 / 176.0)
            + k5 * (-5103.0 / 18656.0))
            * h,
    )?;
    let y_new = y
        + (k1 * (35.0 / 384.0)
            + k3 * (500.0 / 1113.0)
            + k4 * (125.0 / 192.0)
            + k5 * (-2187.0 / 6784.0)
            + k6 * (11.0 / 84.0))
            * h;
    Ok((y_new, [k1, k2, k3, k4, k5, k6]))
}

/// The local error estimate of a step: the 5th-order solution less the embedded 4th-order one,
/// from the stages and k7 = f(t + h, y_new).
pub fn error<const N: usize>(
    k: &[SVector<f64, N>; 6],
    k7: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N> {
    let [k1, _, k3, k4, k5, k6] = k;
    // b − b̂: the 5th-order weights less the embedded 4th-order ones.
    (k1 * (71.0 / 57600.0)
        + k3 * (-71.0 / 16695.0)
        + k4 * (71.0 / 1920.0)
        + k5 * (-17253.0 / 339200.0)
        + k6 * (22.0 / 525.0)
        + k7 * (-1.0 / 40.0))
        * h
}
