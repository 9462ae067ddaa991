//! The bridge's configuration (`bridge.toml`): every field optional, the built-in defaults equal
//! the shipped `bridge/bridge.toml`, which is the paper's scenario with the airship law in the
//! autopilot (a test keeps the two equal). Field documentation here is the reference; the
//! shipped file repeats it as comments.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::OnceLock;

use crane_model::params::AIRSHIP_INTERNAL as AIRSHIP_LAW;

use serde::{Deserialize, Serialize};

/// Lockstep (PX4 SITL over TCP) or wall-clock paced (UDP).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Lockstep,
    Realtime,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `lockstep` (the bridge is PX4's simulator over TCP) or `realtime` (UDP, wall clock).
    pub mode: Mode,
    pub sim: Sim,
    pub autopilot: Autopilot,
    pub realtime: Realtime,
    pub site: Site,
    pub sensors: Sensors,
    pub thrust: Thrust,
    pub weather: Weather,
    pub fmu: FmuMap,
    pub gcs: Gcs,
}

/// The simulated clock and one run.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    /// Communication step of the FMU and period of HIL_SENSOR, s (PX4: 250 Hz IMU).
    pub step: f64,
    /// Length of one run, simulated s; a run ends there (or when the autopilot leaves).
    pub duration: f64,
    /// `time_usec` of simulated t = 0, µs. Not 0: PX4's uORB reads a zero timestamp as
    /// "never published".
    pub clock_start_us: u64,
    /// Before the first HIL_ACTUATOR_CONTROLS: how long to wait for it after each HIL_SENSOR
    /// before stepping with zero thrust, s. Default: one step (real-time pace while PX4 boots).
    pub startup_wait: Option<f64>,
    /// In lockstep: how long to wait for the reply to a HIL_SENSOR before stepping on with
    /// the last thrust (and counting a timeout), s.
    pub lockstep_timeout: f64,
    /// How long an autopilot may stay silent before its first HEARTBEAT, or leave the bridge's
    /// frames unread, before the connection is closed, s.
    pub link_timeout: f64,
    /// MAVLink system and component id of the simulator's frames (PX4 ignores them).
    pub system_id: u8,
    pub component_id: u8,
    /// Lockstep pace: simulated seconds per wall-clock second (1 real time, N N× real time, in
    /// the spirit of PX4_SIM_SPEED_FACTOR); 0: as fast as the autopilot answers.
    pub speed: f64,
    /// When a run starts: at the autopilot's connection, or when it arms.
    pub start: Start,
}

/// When a lockstep run starts (docs/bridge.md, "Runs that start and end with the autopilot").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Start {
    /// At the autopilot's HEARTBEAT; one run per connection.
    Connect,
    /// When HIL_ACTUATOR_CONTROLS reports SAFETY_ARMED; disarming ends the run. Until then the
    /// plant rests at its initial state while the sensors stream and lockstep goes on.
    Armed,
}

/// The PX4 SITL simulator link (lockstep mode).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Autopilot {
    /// TCP address the bridge listens on; PX4 connects to port 4560 + instance.
    pub listen: String,
}

/// Wall-clock mode over UDP.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Realtime {
    /// UDP address the bridge listens on for thruster commands (not 14550, ground stations',
    /// nor PX4's own MAVLink ports 14540…14580 + instance, 18570 + instance).
    pub listen: String,
    /// Where the sensor messages go; empty: back to the last sender.
    pub send_to: String,
    /// Steps per wall-clock second; each advances the FMU by 1/rate simulated seconds.
    pub rate: f64,
}

/// Where the airship is: the reference for GPS, barometer and magnetometer.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    /// Home (x_A = 0): latitude and longitude, degrees (default: PX4's SITL home, Zurich).
    pub home_lat: f64,
    pub home_lon: f64,
    /// Altitude above mean sea level, m (the planar model keeps it constant).
    pub altitude: f64,
    /// Heading of the airship's axis (+x_A), degrees clockwise from north.
    pub heading: f64,
    /// Earth's magnetic field in NED, gauss (default: Zurich, WMM 2025).
    pub mag_field: [f64; 3],
}

/// Which messages the bridge sends besides HIL_SENSOR (every step).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// HIL_GPS rate, Hz (0: off).
    pub gps_rate: f64,
    /// HIL_STATE_QUATERNION rate until SET_MESSAGE_INTERVAL asks otherwise, Hz (0: off).
    pub state_rate: f64,
    /// ODOMETRY (float position and velocity) rate, Hz; 0 (default): off, since PX4 may fuse
    /// it as visual odometry.
    pub odometry_rate: f64,
    /// Satellites reported in HIL_GPS.
    pub satellites: u8,
    /// Horizontal and vertical GPS accuracy, cm (PX4 reads HIL_GPS eph/epv as cm). With
    /// `noise`, also the stationary σ of the GPS position error: `gps_eph` north and east,
    /// `gps_epv` down (PX4 takes eph as the per-axis position σ).
    pub gps_eph: u16,
    pub gps_epv: u16,
    /// Sensor noise on HIL_SENSOR (accelerometer, gyro, magnetometer, barometer) and HIL_GPS
    /// (position, velocity); HIL_STATE_QUATERNION and ODOMETRY stay exact. Without it every
    /// sample at rest is bit-identical, and PX4's DataValidator marks such a sensor stale (100
    /// samples within 1e-6) and never arms. `false`: the exact values.
    pub noise: bool,
    /// Seed of the noise: each channel (accel, gyro, mag, baro, GPS position, GPS velocity) draws
    /// from its own stream of it, so one seed and configuration give a bit-for-bit repeatable
    /// sensor stream, and one channel's settings do not change another's noise.
    pub seed: u64,
    /// Accelerometer, m/s² (body FRD); defaults: a BMI088-class part.
    pub accel: SensorNoise,
    /// Gyro, rad/s; defaults: a BMI088-class part.
    pub gyro: SensorNoise,
    /// Magnetometer, gauss; defaults: an IST8310-class part.
    pub mag: SensorNoise,
    /// Barometer (abs_pressure), hPa; defaults: an MS5611-class part.
    pub baro: SensorNoise,
    pub gps: GpsNoise,
}

/// One sensor's noise, per axis, in the sensor's unit: white noise plus a slowly wandering bias
/// (first-order Gauss–Markov). A table may give only some keys; the others keep that sensor's
/// defaults (bridge.toml: BMI088-like accelerometer and gyro, IST8310-like magnetometer,
/// MS5611-like barometer).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// White-noise density N, unit/√Hz: per sample σ = N·√(1/dt) at sample interval dt.
    pub density: f64,
    /// Stationary σ of the bias, unit; the turn-on bias is drawn from it.
    pub bias: f64,
    /// Correlation time τ of the bias, s (> 0).
    pub bias_tau: f64,
}

/// GPS noise. The position error is Gauss–Markov per axis with the stationary σ of
/// `sensors.gps_eph` (north, east) and `sensors.gps_epv` (down), consistent with the accuracy
/// HIL_GPS reports. Correlated, not white, on purpose: EKF2's preflight "GPS Horizontal Pos
/// Drift" check low-passes the position derivative (10 s time constant) against 0.1 m/s, and
/// white 0.3 m noise at 10 Hz runs at that limit (it fails in 7 of 20 runs of 60 s).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GpsNoise {
    /// σ of the (white) velocity error per NED axis, m/s.
    pub velocity: f64,
    /// Correlation time τ of the position error, s (> 0).
    pub position_tau: f64,
}

/// Thruster commands to the airship force (F_Ax, F_Ay).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Thrust {
    /// F_A along each channel's axis = Σ newtons · clamp((control[index] − zero)/(full − zero),
    /// −1, 1) over the channels of that axis.
    pub channels: Vec<Channel>,
    /// Real-time mode: the message carrying the commands, `actuator_output_status` or
    /// `servo_output_raw`.
    pub source: ThrustSource,
    /// Real-time mode: ACTUATOR_OUTPUT_STATUS values are `normalized` (−1…1) or `pwm` (µs).
    pub units: ThrustUnits,
    /// Real-time mode: SERVO_OUTPUT_RAW of this `port` only (PX4 sends MAIN as 0, AUX as 1).
    pub servo_port: u8,
    /// PWM (µs) to control: (pwm − pwm_centre) / (pwm_max − pwm_centre), clamped to −1…1.
    pub pwm_centre: f64,
    pub pwm_max: f64,
    /// Real-time mode: a command older than this (wall s) is stale; thrust goes to zero.
    pub stale_after: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Channel {
    /// Index into HIL_ACTUATOR_CONTROLS.controls (or the real-time message's array).
    pub index: usize,
    /// Force at full forward thrust, N (500 N: above the scenario's 274 N peak, never saturates).
    pub newtons: f64,
    /// The control value of no thrust (0 for a control in −1…1; 0.5 for PX4's reversible motors,
    /// encoded 0…1 with 0.5 stopped) ...
    pub zero: f64,
    /// ... and of full forward thrust: thrust = newtons · clamp((u − zero)/(full − zero), −1, 1).
    pub full: f64,
    /// The axis it pushes along: `x` the airship's (F_Ax, `fmu.thrust`), `y` across it to port
    /// (F_Ay, `fmu.thrust_y`: a lateral thruster; motion = spatial).
    pub axis: Axis,
}

/// The airship's horizontal axes in the model's frame: X along the heading, Y to port.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustSource {
    ActuatorOutputStatus,
    ServoOutputRaw,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ThrustUnits {
    Normalized,
    Pwm,
}

/// Gust telemetry: WIND_COV (common) and WIND (ardupilotmega).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Weather {
    /// UDP address of the weather endpoint; empty (default): none, the FMU's own Ricker gust
    /// acts. When set, the FMU's gust is switched off (`fmu.gust_off`).
    pub listen: String,
    /// Also take WIND_COV/WIND from the autopilot link. Off: PX4 publishes WIND_COV as its own
    /// wind estimate, and feeding that back as a force closes a loop.
    pub from_autopilot: bool,
    /// `drag`: the value is a wind speed, m/s, turned into a force by the drag law;
    /// `force`: the value is the force along the airship axis, N.
    pub mode: WindMode,
    /// Drag law F = ½ ρ C_d A |v| v: air density, kg/m³ (ISA sea level) ...
    pub air_density: f64,
    /// ... drag coefficient on the reference area ...
    pub drag_coefficient: f64,
    /// ... and reference area, m² (with C_d: 200 N at a 4.3 m/s gust): the surge area, for
    /// the wind's component along the airship's axis ...
    pub reference_area: f64,
    /// ... and the sway area for the component across it, m²: F_i = ½ ρ C_d A_i |v| v_i with
    /// |v| the horizontal wind speed (motion = spatial; docs/bridge.md, Gusts).
    pub sway_area: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WindMode {
    Drag,
    Force,
}

/// Which FMU variables the bridge reads and writes, by name: the only link between the
/// MAVLink side and the model.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FmuMap {
    /// Input for the thruster force, N.
    pub thrust: String,
    /// Input for the gust force from the weather source, N.
    pub gust: String,
    /// Inputs for the y components of both (motion = spatial; the planar model ignores them).
    pub thrust_y: String,
    pub gust_y: String,
    /// Outputs: the airship's position, velocity and acceleration along its axis ...
    pub position: String,
    pub velocity: String,
    pub acceleration: String,
    /// ... and across it, to port (0 in the planar model).
    pub position_y: String,
    pub velocity_y: String,
    pub acceleration_y: String,
    /// Parameter set to 0 when a weather source is configured (the FMU's own gust).
    pub gust_off: String,
    /// Real parameter: the gravity the model moves under, m/s², read after initialisation
    /// (its start value, or the one `parameters` sets); the accelerometer reads a − g.
    pub gravity: String,
    /// Start values set before initialisation (numbers or booleans), by variable name. A
    /// file's table is merged into the defaults (one line such as `model = 2` must not drop
    /// `"ctrl.airshipInternal" = false`, which makes the FMU use the autopilot's thrust).
    pub parameters: BTreeMap<String, Value>,
}

/// The ground-station side: the crane as a MAVLink component (docs/gcs.md).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Gcs {
    /// Off: no ground-station endpoint at all.
    pub enabled: bool,
    /// The airship's MAVLink system id; the crane is one of its components. Not 255 or 245:
    /// ground stations use those (QGroundControl 255/190, MAVProxy 255/230, MAVSDK 245/190).
    pub system_id: u8,
    /// The crane's component id: MAV_COMP_ID_WINCH.
    pub component_id: u8,
    /// Also present the airship as component 1 (MAV_TYPE_AIRSHIP), because QGroundControl
    /// lists only vehicles with a component 1. Only for a bench without an autopilot: a real
    /// autopilot owns component 1.
    pub airship_component: bool,
    /// UDP endpoints, each listening on its own socket and sending from it.
    pub endpoints: Vec<GcsEndpoint>,
    /// Telemetry rates (wall clock), Hz; 0: off until SET_MESSAGE_INTERVAL asks for it.
    pub rates: GcsRates,
    /// Accepted PARAM_SET values are saved here (TOML) and read back at start-up; empty: not
    /// saved.
    pub param_file: String,
    /// The hanging cable length (m) DO_WINCH DELIVER lowers the load to, then holds (clipped
    /// to the hoist's range, `hoist.lMin` … `cable.length` + `cable.stored`, with a notice).
    pub deliver_length: f64,
    pub signing: Signing,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GcsEndpoint {
    /// UDP address the endpoint listens on (port 0: any free port, logged at start-up).
    pub listen: String,
    /// Where heartbeats and telemetry go besides every peer that talks to the endpoint (ground
    /// stations in `udpin` mode listen on 14550 and answer the sender's address).
    pub send_to: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GcsRates {
    pub winch_status: f64,
    /// NAMED_VALUE_FLOAT: θ, δ, x_C, F_C and the tip deflection.
    pub named_values: f64,
    /// DEBUG_FLOAT_ARRAY: the eight winch speeds, accelerations and tensions.
    pub debug_arrays: f64,
    /// LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE of the airship. Off by default:
    /// beside a real autopilot these are the autopilot's to send, and a ground station would mix
    /// two sources for one vehicle; on a bench with the stand-in (or with
    /// `airship_component`) turn them on.
    pub position: f64,
}

/// MAVLink 2 signing of the ground-station link.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Signing {
    /// File holding the 32-byte secret key (raw, or 64 hex digits); empty: no signing, and a
    /// warning at start-up.
    pub key_file: String,
    /// Link id of the bridge's signatures.
    pub link_id: u8,
    /// Where the last signing timestamp is kept, so timestamps only move forward across
    /// restarts; empty: the key file's name with `.timestamp` appended.
    pub timestamp_file: String,
    /// Read-only messages accepted unsigned when a key is set (only HEARTBEAT,
    /// PARAM_REQUEST_LIST and PARAM_REQUEST_READ may be listed). Everything else must be
    /// signed with the key, and is refused (and counted by reason) otherwise.
    pub accept_unsigned: Vec<String>,
}

/// Messages that change nothing, the only ones that may be accepted unsigned.
pub const READ_ONLY: [&str; 3] = ["HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"];

/// A start value: a number or a boolean.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Value {
    Bool(bool),
    Number(f64),
}

impl Value {
    pub fn as_f64(self) -> f64 {
        match self {
            Value::Bool(b) => f64::from(u8::from(b)),
            Value::Number(x) => x,
        }
    }
}

/// The bridge's defaults: the shipped `bridge/bridge.toml`, compiled in. It is the only place
/// where a default is written; every section's `Default` is its part of this file.
pub const DEFAULTS: &str = include_str!("../bridge.toml");

impl Default for Config {
    fn default() -> Self {
        static DEFAULT: OnceLock<Config> = OnceLock::new();
        DEFAULT
            .get_or_init(|| {
                toml::from_str(DEFAULTS)
                    .unwrap_or_else(|e| panic!("bridge.toml does not read as a Config: {e}"))
            })
            .clone()
    }
}

/// Each section's default is its part of [`DEFAULTS`].
macro_rules! section_defaults {
    ($($ty:ty => $($field:ident).+;)*) => {
        $(impl Default for $ty {
            fn default() -> Self {
                Config::default().$($field).+
            }
        })*
    };
}

section_defaults! {
    Sim => sim;
    Autopilot => autopilot;
    Realtime => realtime;
    Site => site;
    Sensors => sensors;
    GpsNoise => sensors.gps;
    Thrust => thrust;
    Weather => weather;
    FmuMap => fmu;
    Gcs => gcs;
    GcsRates => gcs.rates;
    Signing => gcs.signing;
}

impl Default for GcsEndpoint {
    fn default() -> Self {
        Config::default().gcs.endpoints.swap_remove(0)
    }
}

impl Config {
    /// Reads a TOML file; unknown keys are errors (a typo must not pass silently).
    pub fn read(path: &Path) -> Result<Config, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let config = Config::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        config
            .check()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(config)
    }

    /// A configuration text over the defaults ([`DEFAULTS`], merged by [`merge`]), not yet
    /// checked; unknown keys are errors.
    pub fn from_toml(text: &str) -> Result<Config, String> {
        let mut root: toml::Table = toml::from_str(DEFAULTS).map_err(|e| e.to_string())?;
        let top: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        no_retired_keys(&top)?;
        merge(&mut root, top)?;
        toml::Value::Table(root)
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())
    }

    /// The configuration with `KEY=VALUE` overrides, checked. KEY is a TOML key (dotted, with
    /// quoted parts for names that hold dots: `fmu.parameters."gust.A"`), VALUE a TOML value
    /// (`5`, `"armed"`, `[1, 2]`; a bare word is taken as a string).
    pub fn with_overrides(self, sets: &[String]) -> Result<Config, String> {
        if sets.is_empty() {
            return Ok(self);
        }
        let mut root = toml::Table::try_from(&self).map_err(|e| e.to_string())?;
        for set in sets {
            let (key, text) = set
                .split_once('=')
                .ok_or_else(|| format!("--set {set}: not KEY=VALUE"))?;
            // TOML itself reads the key path and the value; a bare word becomes a string.
            let line = toml::from_str::<toml::Table>(&format!("{key} = {text}")).or_else(|_| {
                let quoted = toml::Value::String(text.to_string()).to_string();
                toml::from_str::<toml::Table>(&format!("{key} = {quoted}"))
            });
            let line = line.map_err(|e| format!("--set {set}: {e}"))?;
            no_retired_keys(&line).map_err(|e| format!("--set {set}: {e}"))?;
            merge(&mut root, line).map_err(|e| format!("--set {set}: {e}"))?;
        }
        let c: Config = toml::Value::Table(root)
            .try_into()
            .map_err(|e| format!("--set: {e}"))?;
        c.check()?;
        Ok(c)
    }

    /// The file's configuration, or the built-in one without a file.
    pub fn read_or_default(path: Option<&Path>) -> Result<Config, String> {
        path.map_or_else(|| Ok(Config::default()), Config::read)
    }

    /// Whether a weather endpoint or the autopilot link supplies the gust.
    pub fn has_weather(&self) -> bool {
        !self.weather.listen.is_empty() || self.weather.from_autopilot
    }

    /// The wait for the first HIL_ACTUATOR_CONTROLS, s.
    pub fn startup_wait(&self) -> f64 {
        self.sim.startup_wait.unwrap_or(self.sim.step)
    }

    /// The lockstep step in µs.
    pub fn step_us(&self) -> u64 {
        (self.sim.step * 1e6).round() as u64
    }

    /// The number of steps of one run.
    pub fn steps(&self) -> u64 {
        (self.sim.duration / self.sim.step).round() as u64
    }

    /// `time_usec` of simulated time `t`.
    pub fn time_usec(&self, t: f64) -> u64 {
        self.sim.clock_start_us + (t * 1e6).round() as u64
    }

    /// Simulated time of a `time_usec`.
    pub fn sim_time(&self, time_usec: u64) -> f64 {
        (time_usec as f64 - self.sim.clock_start_us as f64) * 1e-6
    }

    /// Every value in its domain, with the field named.
    pub fn check(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be a finite number > 0"))
            }
        };
        let non_negative = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be a finite number ≥ 0"))
            }
        };
        positive("sim.step", self.sim.step)?;
        if (self.sim.step * 1e6 - self.step_us() as f64).abs() > 1e-6 {
            return Err(format!(
                "sim.step = {}: must be a whole number of microseconds (time_usec)",
                self.sim.step
            ));
        }
        positive("sim.duration", self.sim.duration)?;
        if self.steps() < 1 || self.steps() > 1_000_000_000 {
            return Err("sim.duration / sim.step must be between 1 and 1e9 steps".into());
        }
        // Waits are bounded so they stay representable as durations (and sane).
        let wait = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 && v <= 3600.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be > 0 and at most 3600 s"))
            }
        };
        if let Some(w) = self.sim.startup_wait {
            wait("sim.startup_wait", w)?;
        }
        wait("sim.lockstep_timeout", self.sim.lockstep_timeout)?;
        wait("sim.link_timeout", self.sim.link_timeout)?;
        wait("thrust.stale_after", self.thrust.stale_after)?;
        if !(self.realtime.rate.is_finite() && (0.01..=1e6).contains(&self.realtime.rate)) {
            return Err(format!(
                "realtime.rate = {}: must be between 0.01 and 1e6 steps per second",
                self.realtime.rate
            ));
        }
        for (name, addr) in [
            ("autopilot.listen", &self.autopilot.listen),
            ("realtime.listen", &self.realtime.listen),
        ] {
            parse_addr(name, addr)?;
        }
        for (name, addr) in [
            ("realtime.send_to", &self.realtime.send_to),
            ("weather.listen", &self.weather.listen),
        ] {
            if !addr.is_empty() {
                parse_addr(name, addr)?;
            }
        }
        if !(-90.0..=90.0).contains(&self.site.home_lat) {
            return Err(format!(
                "site.home_lat = {}: must be in −90…90",
                self.site.home_lat
            ));
        }
        if !(-180.0..=180.0).contains(&self.site.home_lon) {
            return Err(format!(
                "site.home_lon = {}: must be in −180…180",
                self.site.home_lon
            ));
        }
        for (name, v) in [
            ("site.altitude", self.site.altitude),
            ("site.heading", self.site.heading),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} = {v}: must be finite"));
            }
        }
        if !self.site.mag_field.iter().all(|v| v.is_finite()) {
            return Err("site.mag_field: must be finite".into());
        }
        for (name, v) in [
            ("sensors.gps_rate", self.sensors.gps_rate),
            ("sensors.state_rate", self.sensors.state_rate),
            ("sensors.odometry_rate", self.sensors.odometry_rate),
        ] {
            non_negative(name, v)?;
        }
        let s = &self.sensors;
        for (name, n) in [
            ("sensors.accel", &s.accel),
            ("sensors.gyro", &s.gyro),
            ("sensors.mag", &s.mag),
            ("sensors.baro", &s.baro),
        ] {
            non_negative(&format!("{name}.density"), n.density)?;
            non_negative(&format!("{name}.bias"), n.bias)?;
            positive(&format!("{name}.bias_tau"), n.bias_tau)?;
        }
        non_negative("sensors.gps.velocity", s.gps.velocity)?;
        positive("sensors.gps.position_tau", s.gps.position_tau)?;
        if self.thrust.channels.is_empty() {
            return Err("thrust.channels: at least one channel".into());
        }
        for c in &self.thrust.channels {
            if c.index >= 16 {
                return Err(format!(
                    "thrust.channels: index {} must be < 16 (HIL_ACTUATOR_CONTROLS has 16)",
                    c.index
                ));
            }
            if !c.newtons.is_finite() {
                return Err(format!(
                    "thrust.channels: newtons = {} must be finite",
                    c.newtons
                ));
            }
        }
        for c in &self.thrust.channels {
            if !(c.zero.is_finite() && c.full.is_finite() && c.full != c.zero) {
                return Err(format!(
                    "thrust.channels: zero = {}, full = {} must be finite and differ",
                    c.zero, c.full
                ));
            }
        }
        let speed = self.sim.speed;
        if !(speed == 0.0 || (speed.is_finite() && (1e-3..=1e6).contains(&speed))) {
            return Err(format!(
                "sim.speed = {speed}: must be 0 (as fast as the autopilot answers) or a pace between 0.001 and 1e6"
            ));
        }
        if !(self.thrust.pwm_max.is_finite()
            && self.thrust.pwm_centre.is_finite()
            && self.thrust.pwm_max > self.thrust.pwm_centre)
        {
            return Err("thrust.pwm_max must be finite and above thrust.pwm_centre".into());
        }
        positive("weather.air_density", self.weather.air_density)?;
        positive("weather.drag_coefficient", self.weather.drag_coefficient)?;
        positive("weather.reference_area", self.weather.reference_area)?;
        positive("weather.sway_area", self.weather.sway_area)?;
        self.check_gcs()?;
        for (name, v) in &self.fmu.parameters {
            if !v.as_f64().is_finite() {
                return Err(format!("fmu.parameters.\"{name}\": must be finite"));
            }
        }
        if self
            .fmu
            .parameters
            .get(AIRSHIP_LAW)
            .is_some_and(|v| v.as_f64() != 0.0)
        {
            return Err(format!(
                "fmu.parameters.\"{AIRSHIP_LAW}\" = true: the FMU would fly the airship by its own law and ignore the autopilot's thrust ({}); leave it false beside an autopilot",
                self.fmu.thrust
            ));
        }
        Ok(())
    }
}

impl Config {
    fn check_gcs(&self) -> Result<(), String> {
        let g = &self.gcs;
        if matches!(g.system_id, 0 | 245 | 255) {
            return Err(format!(
                "gcs.system_id = {}: must be 1…254 and not 245 (ground stations use 245 and 255)",
                g.system_id
            ));
        }
        if g.component_id == 0 || (g.airship_component && g.component_id == 1) {
            return Err(format!(
                "gcs.component_id = {}: must not be 0 (broadcast) or 1 with gcs.airship_component",
                g.component_id
            ));
        }
        if g.enabled && g.endpoints.is_empty() {
            return Err("gcs.endpoints: at least one endpoint (or gcs.enabled = false)".into());
        }
        for (k, e) in g.endpoints.iter().enumerate() {
            parse_addr(&format!("gcs.endpoints[{k}].listen"), &e.listen)?;
            for to in &e.send_to {
                parse_addr(&format!("gcs.endpoints[{k}].send_to"), to)?;
            }
        }
        for (name, v) in [
            ("gcs.rates.winch_status", g.rates.winch_status),
            ("gcs.rates.named_values", g.rates.named_values),
            ("gcs.rates.debug_arrays", g.rates.debug_arrays),
            ("gcs.rates.position", g.rates.position),
        ] {
            if !(v == 0.0 || (v.is_finite() && (1e-3..=1000.0).contains(&v))) {
                return Err(format!(
                    "{name} = {v}: must be 0 (off) or between 0.001 and 1000 Hz"
                ));
            }
        }
        if !(g.deliver_length.is_finite() && g.deliver_length > 0.0) {
            return Err(format!(
                "gcs.deliver_length = {}: must be a positive length, m",
                g.deliver_length
            ));
        }
        for m in &g.signing.accept_unsigned {
            if !READ_ONLY.contains(&m.as_str()) {
                return Err(format!(
                    "gcs.signing.accept_unsigned: \"{m}\" is not one of the read-only messages {READ_ONLY:?}"
                ));
            }
        }
        Ok(())
    }
}

/// Sets every leaf of `from` in `into`, making the tables on the way (an override).
/// Lays `from` over `into`: tables merge key by key (so a file's `[fmu.parameters]` adds to the
/// defaults' instead of replacing them); any other value replaces. A list of tables
/// (`[[gcs.endpoints]]`, `thrust.channels`) replaces the list, and each of its tables takes the
/// keys it does not give from the first table of the list it replaces (the default entry).
fn merge(into: &mut toml::Table, from: toml::Table) -> Result<(), String> {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(t)), toml::Value::Table(sub)) => merge(t, sub)?,
            (Some(_), toml::Value::Table(_)) => return Err(format!("{k} is not a table")),
            (Some(toml::Value::Array(old)), toml::Value::Array(new)) => {
                let template = match old.first() {
                    Some(toml::Value::Table(t)) => Some(t.clone()),
                    _ => None,
                };
                let mut list = Vec::with_capacity(new.len());
                for item in new {
                    match (&template, item) {
                        (Some(t), toml::Value::Table(entry)) => {
                            let mut full = t.clone();
                            merge(&mut full, entry)?;
                            list.push(toml::Value::Table(full));
                        }
                        (_, item) => list.push(item),
                    }
                }
                into.insert(k, toml::Value::Array(list));
            }
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
    Ok(())
}

/// Keys that were settings once, with what took their place: a file that still has one is told
/// rather than refused as if it had a typo.
const RETIRED: [(&str, &str, &str); 1] = [(
    "site",
    "gravity",
    "the accelerometer uses the FMU's gravity (the parameter `fmu.gravity` names); set it as the FMU's start value, fmu.parameters.g = <m/s²>",
)];

fn no_retired_keys(t: &toml::Table) -> Result<(), String> {
    for (section, key, instead) in RETIRED {
        let found = t
            .get(section)
            .and_then(toml::Value::as_table)
            .is_some_and(|s| s.contains_key(key));
        if found {
            return Err(format!("{section}.{key} is no longer a setting: {instead}"));
        }
    }
    Ok(())
}

/// A socket address, with the field named when it is not one.
pub fn parse_addr(field: &str, text: &str) -> Result<SocketAddr, String> {
    text.parse()
        .map_err(|_| format!("{field} = \"{text}\": not an address such as 127.0.0.1:4560"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// bridge.toml is the only source of defaults: without any one of its keys the defaults do
    /// not read, so no default hides in the code.
    #[test]
    fn every_default_is_in_bridge_toml_and_nowhere_else() {
        fn leaves(t: &toml::Table, prefix: &[String], out: &mut Vec<Vec<String>>) {
            for (k, v) in t {
                let mut path = prefix.to_vec();
                path.push(k.clone());
                match v {
                    toml::Value::Table(sub) if k != "parameters" => leaves(sub, &path, out),
                    _ => out.push(path),
                }
            }
        }
        fn remove(t: &mut toml::Table, path: &[String]) {
            match path {
                [last] => {
                    t.remove(last);
                }
                [first, rest @ ..] => {
                    if let Some(toml::Value::Table(sub)) = t.get_mut(first) {
                        remove(sub, rest);
                    }
                }
                [] => {}
            }
        }
        let full: toml::Table = toml::from_str(DEFAULTS).unwrap();
        let mut keys = Vec::new();
        leaves(&full, &[], &mut keys);
        assert!(keys.len() > 60, "{} keys", keys.len());
        for path in keys {
            let mut t = full.clone();
            remove(&mut t, &path);
            let read: Result<Config, _> = toml::Value::Table(t).try_into();
            assert!(
                read.is_err(),
                "{} has a default outside bridge.toml",
                path.join(".")
            );
        }
        // A list entry takes what it does not give from the default entry.
        let c = Config::from_toml("[[gcs.endpoints]]\nlisten = \"127.0.0.1:14600\"\n").unwrap();
        assert_eq!(c.gcs.endpoints[0].send_to, GcsEndpoint::default().send_to);
        let c = Config::from_toml("[thrust]\nchannels = [{ index = 1, newtons = 9.0 }]\n").unwrap();
        assert_eq!(
            (c.thrust.channels[0].zero, c.thrust.channels[0].full),
            (0.0, 1.0)
        );
    }

    #[test]
    fn the_shipped_file_equals_the_built_in_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bridge.toml");
        assert_eq!(Config::read(&path).unwrap(), Config::default());
    }

    #[test]
    fn unknown_keys_and_bad_values_are_refused_with_the_field_named() {
        let e = Config::from_toml("[sim]\nstepp = 0.01\n").unwrap_err();
        assert!(e.to_string().contains("stepp"), "{e}");
        let c: Config = Config::from_toml("[sim]\nstep = -1\n").unwrap();
        assert!(c.check().unwrap_err().contains("sim.step"));
        let c: Config = Config::from_toml("[weather]\nlisten = \"nowhere\"\n").unwrap();
        assert!(c.check().unwrap_err().contains("weather.listen"));
        let c: Config = Config::from_toml("[thrust]\nchannels = []\n").unwrap();
        assert!(c.check().unwrap_err().contains("thrust.channels"));
        let c: Config = Config::from_toml("[gcs.rates]\nwinch_status = 1e-30\n").unwrap();
        assert!(c.check().unwrap_err().contains("gcs.rates.winch_status"));
        let c: Config = Config::from_toml("[sensors.gyro]\nbias_tau = 0\n").unwrap();
        assert!(c.check().unwrap_err().contains("sensors.gyro.bias_tau"));
        let c: Config = Config::from_toml("[sensors.gps]\nvelocity = -1\n").unwrap();
        assert!(c.check().unwrap_err().contains("sensors.gps.velocity"));
        let e = Config::from_toml("[sensors.mag]\nsigma = 1\n").unwrap_err();
        assert!(e.to_string().contains("sigma"), "{e}");
        let c: Config = Config::from_toml("[gcs]\nsystem_id = 255\n").unwrap();
        assert!(c.check().unwrap_err().contains("gcs.system_id"));
        let c: Config =
            Config::from_toml("[gcs.signing]\naccept_unsigned = [\"PARAM_SET\"]\n").unwrap();
        assert!(c.check().unwrap_err().contains("PARAM_SET"));
    }

    #[test]
    fn a_retired_key_is_refused_with_what_replaced_it() {
        let e = Config::from_toml("[site]\ngravity = 9.8\n").unwrap_err();
        assert!(
            e.contains("site.gravity") && e.contains("fmu.parameters.g"),
            "{e}"
        );
        let e = Config::default()
            .with_overrides(&["site.gravity=9.8".into()])
            .unwrap_err();
        assert!(e.contains("--set") && e.contains("fmu.parameters.g"), "{e}");
        // The replacement reads.
        let c = Config::default()
            .with_overrides(&["fmu.parameters.g=9.8".into()])
            .unwrap();
        assert_eq!(c.fmu.parameters.get("g"), Some(&Value::Number(9.8)));
    }

    #[test]
    fn overrides_set_dotted_keys_and_refuse_unknown_ones() {
        let c = Config::default()
            .with_overrides(&[
                "sim.speed=5".into(),
                "sim.start=\"armed\"".into(),
                "autopilot.listen=127.0.0.1:4561".into(),
            ])
            .unwrap();
        assert_eq!((c.sim.speed, c.sim.start), (5.0, Start::Armed));
        assert_eq!(c.autopilot.listen, "127.0.0.1:4561");
        let e = Config::default()
            .with_overrides(&["sim.sped=5".into()])
            .unwrap_err();
        assert!(e.contains("sped"), "{e}");
        let e = Config::default()
            .with_overrides(&["sim.speed=-1".into()])
            .unwrap_err();
        assert!(e.contains("sim.speed"), "{e}");
        // A pace too slow to wait out (or to represent) is refused, 0 is unpaced.
        for bad in ["1e-300", "5e-324", "1e-6", "nan", "inf"] {
            let e = Config::default()
                .with_overrides(&[format!("sim.speed={bad}")])
                .unwrap_err();
            assert!(e.contains("sim.speed"), "{bad}: {e}");
        }
        // FMU parameters have dots in their names: a quoted key part.
        let c = Config::default()
            .with_overrides(&["fmu.parameters.\"gust.A\"=0".into()])
            .unwrap();
        assert_eq!(c.fmu.parameters.get("gust.A"), Some(&Value::Number(0.0)));
        assert_eq!(
            c.fmu.parameters.get("ctrl.airshipInternal"),
            Some(&Value::Bool(false)),
            "the other start values stay"
        );
    }

    #[test]
    fn a_files_fmu_parameters_merge_into_the_defaults_and_the_autopilots_thrust_stays_in_use() {
        let c: Config = Config::from_toml("[fmu.parameters]\nmodel = 2\n").unwrap();
        assert_eq!(c.fmu.parameters.get("model"), Some(&Value::Number(2.0)));
        assert_eq!(
            c.fmu.parameters.get("ctrl.airshipInternal"),
            Some(&Value::Bool(false)),
            "the default start value stays"
        );
        c.check().unwrap();
        let c: Config =
            Config::from_toml("[fmu.parameters]\n\"ctrl.airshipInternal\" = true\n").unwrap();
        let e = c.check().unwrap_err();
        assert!(e.contains("ignore the autopilot's thrust"), "{e}");
    }

    #[test]
    fn the_px4_preset_reads_and_maps_main1_and_main2() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/px4-cloudship.toml");
        let c = Config::read(&path).unwrap();
        assert_eq!((c.sim.start, c.sim.speed), (Start::Armed, 1.0));
        let idx: Vec<usize> = c.thrust.channels.iter().map(|ch| ch.index).collect();
        assert_eq!(idx, [0, 1]);
        assert!(c.thrust.channels.iter().all(|ch| ch.zero == 0.5));
        assert_eq!(
            c.fmu.parameters.get("ctrl.airshipInternal"),
            Some(&Value::Bool(false))
        );
        // Not PX4's own ports.
        assert!(!c.realtime.listen.ends_with(":14580") && !c.realtime.listen.ends_with(":14540"));
    }

    #[test]
    fn a_partial_noise_table_keeps_that_sensors_other_defaults() {
        let c: Config = Config::from_toml("[sensors.baro]\ndensity = 0.01\n").unwrap();
        let want = SensorNoise {
            density: 0.01,
            ..Sensors::default().baro
        };
        assert_eq!(c.sensors.baro, want);
        assert_eq!(c.sensors.accel, Sensors::default().accel);
        // What --print-config writes reads back as the same configuration.
        let text = toml::to_string(&c).unwrap();
        assert_eq!(Config::from_toml(&text).unwrap(), c);
    }

    #[test]
    fn clock_maps_simulated_time_to_time_usec_and_back() {
        let c = Config::default();
        assert_eq!(c.time_usec(0.0), 1_000_000);
        assert_eq!(c.time_usec(0.004), 1_004_000);
        assert_eq!(c.sim_time(1_004_000), 0.004);
        assert_eq!(c.steps(), 25_000);
    }
}
