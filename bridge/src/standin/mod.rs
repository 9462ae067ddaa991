//! Stand-ins for what cannot be installed here: PX4's side of the simulator protocol flying the
//! paper's airship law ([`autopilot`]), and a weather station sending the scenario's gust
//! ([`gust_source`]). Both speak only MAVLink, so the bridge sees no difference from the real
//! thing.

pub mod autopilot;
pub mod gust_source;

use crane_model::params::Gust;
use mavlink::dialects::ardupilotmega::{MavMessage, WIND_COV_DATA};

use crate::config::{Site, Weather, WindMode};
use crate::gust::wind_for_forces;

/// The WIND_COV carrying the scenario's Ricker gust at `t` (time stamped `time_usec`) pushing
/// along `direction` (rad, from the airship's axis towards port: the FMU's `gust.direction`):
/// a wind whose drag is the Ricker force, or the force itself in force mode.
pub fn gust_sample(
    site: &Site,
    weather: &Weather,
    gust: &Gust,
    direction: f64,
    t: f64,
    time_usec: u64,
) -> MavMessage {
    let f = crane_model::actuation::ricker(gust, t);
    // Along the axis exactly, without cos 0 and sin 0's rounding.
    let force = if direction == 0.0 {
        [f, 0.0]
    } else {
        let (s, c) = direction.sin_cos();
        [f * c, f * s]
    };
    let [x, y] = match weather.mode {
        WindMode::Drag => wind_for_forces(weather, force),
        WindMode::Force => force,
    };
    let (n, e) = site.ned(x, y);
    MavMessage::WIND_COV(WIND_COV_DATA {
        time_usec,
        wind_x: n as f32,
        wind_y: e as f32,
        wind_z: 0.0,
        var_horiz: 0.0,
        var_vert: 0.0,
        wind_alt: site.altitude as f32,
        horiz_accuracy: 0.0,
        vert_accuracy: 0.0,
    })
}
