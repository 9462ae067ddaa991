//! `airship-autopilot`: PX4's side of the simulator protocol. A TCP client with TCP_NODELAY
//! that sends HEARTBEAT and SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION, takes HIL_SENSOR's
//! `time_usec` as its only clock, and answers each HIL_SENSOR (id 0) with one
//! HIL_ACTUATOR_CONTROLS (lockstep flag, armed) from the paper's airship law
//! F_A = −k_pA (x_A − x_Ad) − k_vA ẋ_A (docs/model-equations.md §5.4), on the state decoded from ODOMETRY when
//! the bridge sends it, else from HIL_STATE_QUATERNION (≈ 1 cm resolution).

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use crane_model::params::Gust;
use mavlink::dialects::ardupilotmega::{
    HilActuatorControlsFlags, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_STATE_QUATERNION_DATA,
    MINOR_MAVLINK_VERSION,
};
use mavlink::MessageData;

use crate::config::Config;
use crate::sensors::{axis_from_odometry, axis_from_state};
use crate::wire::framer::Framer;
use crate::wire::frames::{Outbox, SpinRead};
use crate::wire::Stats;

/// The airship law and where to fly it.
#[derive(Clone, Debug)]
pub struct Options {
    pub connect: SocketAddr,
    /// Site, clock, step, duration, thrust channel: the bridge's config, so both agree.
    pub config: Config,
    pub kp: f64,
    pub kv: f64,
    pub x_set: f64,
    /// Send the scenario's gust as WIND_COV on this link, one sample per step.
    pub gust: Option<Gust>,
    /// Keep trying to connect this long (PX4 retries until the simulator is up).
    pub connect_for: Duration,
    /// MAVLink ids (PX4 instance 0: 1/1).
    pub system_id: u8,
    pub component_id: u8,
    /// Simulated seconds per wall-clock second (PX4's PX4_SIM_SPEED_FACTOR); `None`: as fast
    /// as the simulator steps.
    pub speed: Option<f64>,
}

/// What one flight saw.
#[derive(Clone, Debug, Default)]
pub struct Flight {
    pub replies: u64,
    /// Simulated time of the last HIL_SENSOR, s.
    pub last_time: f64,
    pub used_odometry: bool,
    pub stats: Stats,
}

fn connect(o: &Options) -> Result<TcpStream, String> {
    let start = Instant::now();
    loop {
        match TcpStream::connect_timeout(&o.connect, Duration::from_secs(1)) {
            Ok(s) => return Ok(s),
            Err(e) if start.elapsed() < o.connect_for => {
                log::debug!("connect {}: {e}; retrying", o.connect);
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => {
                return Err(format!(
                    "cannot connect to the simulator at {}: {e}",
                    o.connect
                ))
            }
        }
    }
}

/// Flies one run: from the connection until the sensors' clock reaches `sim.duration`, then
/// closes the link (the bridge keeps the link open between runs: closing it is the autopilot's
/// choice). An error if the bridge closed the link before that or the link failed.
pub fn fly(o: &Options) -> Result<Flight, String> {
    let cfg = &o.config;
    let stream = connect(o)?;
    stream.set_nodelay(true).map_err(|e| e.to_string())?;
    // A silent simulator for this long is a failure, not a hang.
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .map_err(|e| e.to_string())?;
    let mut tx = stream.try_clone().map_err(|e| e.to_string())?;
    let mut rx = Framer::new(SpinRead(stream));
    let mut flight = Flight::default();
    let mut out = Outbox::new(o.system_id, o.component_id);
    out.push(
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_AIRSHIP,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: MINOR_MAVLINK_VERSION,
        }),
        &mut flight.stats,
    );
    // Ground truth at every step, as this stand-in has no estimator.
    out.push(
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: HIL_STATE_QUATERNION_DATA::ID as f32,
            param2: cfg.step_us() as f32,
            ..Default::default()
        }),
        &mut flight.stats,
    );
    out.flush(&mut tx).map_err(|e| e.to_string())?;

    let mut state: Option<(f64, f64)> = None;
    let mut paced_from: Option<Instant> = None;
    let mut first: Option<f64> = None;
    loop {
        let msg = match rx.read(&mut flight.stats.dropped) {
            Ok((_, m)) => m,
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(format!("simulator link: {e}")),
        };
        flight.stats.received(mavlink::Message::message_name(&msg));
        match msg {
            MavMessage::ODOMETRY(m) => {
                flight.used_odometry = true;
                state = Some(axis_from_odometry(&cfg.site, &m));
            }
            MavMessage::HIL_STATE_QUATERNION(m) if !flight.used_odometry => {
                state = Some(axis_from_state(&cfg.site, &m));
            }
            MavMessage::HIL_SENSOR(s) if s.id == 0 => {
                // The flight's time counts from its first reply: the run starts there with
                // `sim.start = "armed"` (the stand-in is armed from its first reply), at the
                // connection with "connect" (then the first reply comes at once).
                let t = cfg.sim_time(s.time_usec) - *first.get_or_insert(cfg.sim_time(s.time_usec));
                // The run is over: the sensors of its last step were answered.
                if t >= cfg.sim.duration - 0.5 * cfg.sim.step {
                    break;
                }
                flight.last_time = t;
                if let Some(speed) = o.speed {
                    // Paced: this reply is not due before t / speed of wall time.
                    let due = *paced_from.get_or_insert_with(Instant::now)
                        + Duration::from_secs_f64(t.max(0.0) / speed);
                    if let Some(wait) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                }
                if let Some(g) = &o.gust {
                    let m = super::gust_sample(&cfg.site, &cfg.weather, g, 0.0, t, s.time_usec);
                    out.push(&m, &mut flight.stats);
                }
                let force = state.map_or(0.0, |(x, v)| -o.kp * (x - o.x_set) - o.kv * v);
                // The paper's airship law along the axis; no lateral thrust.
                let controls = crate::thrust::controls_for(&cfg.thrust, [force, 0.0]);
                out.push(
                    &MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
                        time_usec: s.time_usec,
                        controls,
                        mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
                    }),
                    &mut flight.stats,
                );
                if out.flush(&mut tx).is_err() {
                    break;
                }
                flight.replies += 1;
            }
            _ => {}
        }
    }
    let _ = tx.flush();
    if flight.last_time < cfg.sim.duration - 1.5 * cfg.sim.step {
        return Err(format!(
            "the simulator closed the link at t = {:.3} s, before the end ({} s)",
            flight.last_time, cfg.sim.duration
        ));
    }
    Ok(flight)
}
