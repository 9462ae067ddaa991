//! The bridge as PX4's simulator (the role Gazebo plays for PX4 SITL): a TCP server, with
//! TCP_NODELAY, that waits for the autopilot's HEARTBEAT, then each step sends the sensor
//! messages of the airship's state and applies the one HIL_ACTUATOR_CONTROLS that answers them.
//!
//! Until the first HIL_ACTUATOR_CONTROLS (PX4 sends none before it has booted on the sensor
//! stream) each step waits at most `sim.startup_wait` for it, then steps with zero thrust: real
//! time pace. From the first reply with the lockstep flag on, strict lockstep; without the flag,
//! wall-clock pace with the latest controls.

use std::io::ErrorKind;
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::Message;

use crate::config::{parse_addr, Config};
use crate::fmu_host::{Fmu, HostError};
use crate::gcs::Crane;
use crate::gust::{sample, GustHold};
use crate::plant::{Plant, Record};
use crate::signals;
use crate::thrust;

use super::framer::Framer;
use super::frames::{Outbox, SpinRead};
use super::sensor_stream::SensorStream;
use super::weather::WeatherEndpoint;
use super::{Outcome, Stats};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No HIL_ACTUATOR_CONTROLS yet.
    Startup,
    Lockstep,
    /// Replies without the lockstep flag: wall-clock pace.
    Free,
}

/// What ended a wait for the link.
enum LinkEnd {
    Closed,
    Stopped,
}

/// Timeouts are no error; a closed or failed link ends the run.
fn read_error(e: std::io::Error) -> Result<(), LinkEnd> {
    match e.kind() {
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted => Ok(()),
        ErrorKind::UnexpectedEof => Err(LinkEnd::Closed),
        _ => {
            log::warn!("autopilot link: {e}");
            Err(LinkEnd::Closed)
        }
    }
}

pub struct Server {
    config: Config,
    listener: TcpListener,
    weather: Option<WeatherEndpoint>,
    hold: GustHold,
    /// Whether a weather sample's clock was already warned about.
    clock_warned: bool,
    pub stats: Stats,
    /// The ground-station side (a no-op without one).
    pub crane: Crane,
}

impl Server {
    /// Binds the autopilot link (and the weather endpoint, when configured).
    pub fn bind(config: &Config) -> Result<Server, String> {
        let addr = parse_addr("autopilot.listen", &config.autopilot.listen)?;
        let listener =
            TcpListener::bind(addr).map_err(|e| format!("autopilot link {addr}: {e}"))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| format!("autopilot link {addr}: {e}"))?;
        log::info!(
            "autopilot link listening on tcp {}",
            listener.local_addr().map_err(|e| e.to_string())?
        );
        let weather = WeatherEndpoint::from_config(config)?;
        Ok(Server {
            config: config.clone(),
            listener,
            weather,
            hold: GustHold::new(&config.weather),
            clock_warned: false,
            stats: Stats::default(),
            crane: Crane::default(),
        })
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves autopilot connections, one run each, until SIGINT/SIGTERM, or until one run has
    /// completed when `once`. `done` gets each run's number, how it ended and its record.
    pub fn serve(
        &mut self,
        fmu: &Fmu,
        once: bool,
        record: bool,
        mut done: impl FnMut(u64, Outcome, Option<Record>),
    ) -> Result<(), HostError> {
        loop {
            let stream = loop {
                if signals::stop_requested() {
                    return Ok(());
                }
                if signals::stats_requested() {
                    log::info!("stats:\n{}", self.stats);
                }
                self.poll_weather();
                match self.listener.accept() {
                    Ok((s, peer)) => {
                        log::info!("autopilot connected from {peer}");
                        break s;
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    Err(e) => {
                        log::warn!("accept: {e}");
                        std::thread::sleep(Duration::from_millis(10))
                    }
                }
            };
            let ended = self.session(fmu, stream, record);
            // However the session ended, its instance is gone.
            self.crane.ended();
            let (outcome, rec) = match ended? {
                Some(ended) => ended,
                None if signals::stop_requested() => return Ok(()),
                None => {
                    log::info!("the connection closed before the autopilot's heartbeat");
                    continue;
                }
            };
            let run = self.stats.runs;
            match outcome {
                Outcome::Completed => log::info!("run {run} completed"),
                Outcome::Disconnected => {
                    log::warn!("autopilot link lost during run {run}; waiting for a new connection")
                }
                Outcome::Stopped => log::info!("run {run} stopped"),
            }
            done(run, outcome, rec);
            if outcome == Outcome::Stopped || (once && outcome == Outcome::Completed) {
                return Ok(());
            }
        }
    }

    fn poll_weather(&mut self) {
        if let Some(w) = &self.weather {
            let (hold, warned) = (&mut self.hold, &mut self.clock_warned);
            // A sample stamped beyond two run lengths is on another clock (Unix time, boot time).
            let far = self.config.time_usec(2.0 * self.config.sim.duration);
            w.poll(&self.config.site, &mut self.stats, |s| {
                if s.time_usec > far && !*warned {
                    log::warn!(
                        "weather sample stamped {} µs, far beyond this run (time_usec {} at t = 0): is the source on simulated time?",
                        s.time_usec,
                        self.config.sim.clock_start_us
                    );
                    *warned = true;
                }
                if !hold.push(s) && !*warned {
                    log::warn!("too many gust samples waiting: dropping new ones");
                    *warned = true;
                }
            });
        }
    }

    /// Waits (at most `sim.link_timeout`) for the autopilot's HEARTBEAT, answering commands
    /// meanwhile.
    fn handshake(
        &mut self,
        rx: &mut Framer<SpinRead>,
        tx: &mut TcpStream,
        sensors: &mut SensorStream,
        out: &mut Outbox,
    ) -> Result<(), LinkEnd> {
        let _ = tx.set_read_timeout(Some(Duration::from_millis(50)));
        let give_up = Instant::now() + Duration::from_secs_f64(self.config.sim.link_timeout);
        loop {
            if signals::stop_requested() {
                return Err(LinkEnd::Stopped);
            }
            if Instant::now() > give_up {
                log::warn!(
                    "no HEARTBEAT within {} s: closing the connection",
                    self.config.sim.link_timeout
                );
                return Err(LinkEnd::Closed);
            }
            if signals::stats_requested() {
                log::info!("stats:\n{}", self.stats);
            }
            self.poll_weather();
            match rx.read(&mut self.stats.dropped) {
                Ok((h, MavMessage::HEARTBEAT(hb))) => {
                    self.stats.received("HEARTBEAT");
                    log::info!(
                        "autopilot heartbeat: system {} component {}, {:?}, {:?}",
                        h.system_id,
                        h.component_id,
                        hb.autopilot,
                        hb.mavtype
                    );
                    return Ok(());
                }
                Ok((_, m)) => {
                    self.stats.received(m.message_name());
                    self.other(&m, sensors, out);
                    out.flush(tx).map_err(|_| LinkEnd::Closed)?;
                }
                Err(e) => read_error(e)?,
            }
        }
    }

    /// A message that is not the reply: commands, gust samples from the link (when enabled).
    fn other(&mut self, m: &MavMessage, sensors: &mut SensorStream, out: &mut Outbox) {
        match m {
            MavMessage::COMMAND_LONG(c) => {
                let ack = sensors.command(c);
                out.push(&MavMessage::COMMAND_ACK(ack), &mut self.stats);
            }
            MavMessage::WIND_COV(_) | MavMessage::WIND(_) if self.config.weather.from_autopilot => {
                if let Some(s) = sample(&self.config.site, m) {
                    let _ = self.hold.push(s);
                }
            }
            _ => {}
        }
    }

    /// One run on one connection; `None` if it closed (or a stop came) before the heartbeat.
    fn session(
        &mut self,
        fmu: &Fmu,
        stream: TcpStream,
        record: bool,
    ) -> Result<Option<(Outcome, Option<Record>)>, HostError> {
        let link_error = |e: std::io::Error| HostError {
            fmu: fmu.name().into(),
            function: "autopilot link".into(),
            status: None,
            message: e.to_string(),
        };
        // Without TCP_NODELAY every small reply waits for Nagle's timer: ~0.5× real time.
        stream.set_nodelay(true).map_err(link_error)?;
        stream.set_nonblocking(false).map_err(link_error)?;
        let mut tx = stream.try_clone().map_err(link_error)?;
        // A peer that stops reading must not block the bridge for ever.
        stream
            .set_write_timeout(Some(Duration::from_secs_f64(self.config.sim.link_timeout)))
            .map_err(link_error)?;
        let mut rx = Framer::new(SpinRead(stream));
        let mut cfg = self.config.clone();
        let mut sensors = SensorStream::new(&cfg.site, &cfg.sensors, cfg.sim.step);
        let mut out = Outbox::new(cfg.sim.system_id, cfg.sim.component_id);
        if self
            .handshake(&mut rx, &mut tx, &mut sensors, &mut out)
            .is_err()
        {
            return Ok(None);
        }
        self.stats.runs += 1;
        let run = self.stats.runs;
        self.crane.failsafe(Some(false), None);
        // The values in force from the ground station are this run's start values.
        self.crane.prepare(&mut cfg);
        self.hold.set_law(&cfg.weather);
        let started = Plant::start(fmu, &cfg, cfg.sim.step, &format!("run{run}"), record)
            .and_then(|p| Ok((self.crane.attach(&p)?, p)));
        let (mut tap, mut plant) = started?;
        // A simulator heartbeat, as Gazebo sends (PX4 ignores it; tools like to see one).
        out.push(
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_GENERIC,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
            &mut self.stats,
        );

        let step_us = cfg.step_us();
        let startup_wait = Duration::from_secs_f64(cfg.startup_wait());
        let lockstep_timeout = Duration::from_secs_f64(cfg.sim.lockstep_timeout);
        let mut phase = Phase::Startup;
        let mut force = 0.0;
        let mut disarmed = false;
        let step = Duration::from_secs_f64(cfg.sim.step);
        let run_start = Instant::now();
        let mut read_timeout = Duration::ZERO;
        let mut outcome = Outcome::Completed;
        // Lockstep replies stopped coming (a failsafe the ground station sees).
        let mut replies_missing = false;
        'run: for k in 0..cfg.steps() {
            if signals::stop_requested() {
                outcome = Outcome::Stopped;
                break;
            }
            if signals::stats_requested() {
                log::info!("stats:\n{}", self.stats);
            }
            let step_start = Instant::now();
            let t_us = k * step_us;
            let time_usec = cfg.sim.clock_start_us + t_us;
            let state = plant.state()?;
            sensors.push(&state, t_us, time_usec, &mut out, &mut self.stats);
            if out.flush(&mut tx).is_err() {
                outcome = Outcome::Disconnected;
                break;
            }
            // The reply: one HIL_ACTUATOR_CONTROLS stamped at (or after) this sensor time.
            let mut answered = false;
            // At least one read per step, even with a zero wait; the wait depends on the phase,
            // which a reply may change.
            loop {
                let wait = match phase {
                    Phase::Lockstep => lockstep_timeout,
                    Phase::Startup => startup_wait,
                    Phase::Free => step,
                };
                let left = (step_start + wait).saturating_duration_since(Instant::now());
                // One syscall less per step while the timeout stays the same (lockstep).
                let want = if phase == Phase::Lockstep {
                    wait
                } else {
                    left.max(Duration::from_micros(1))
                };
                if want != read_timeout {
                    let _ = tx.set_read_timeout(Some(want));
                    read_timeout = want;
                }
                match rx.read(&mut self.stats.dropped) {
                    Ok((_, MavMessage::HIL_ACTUATOR_CONTROLS(m))) => {
                        self.stats.received("HIL_ACTUATOR_CONTROLS");
                        let c = thrust::from_hil(&cfg.thrust, &m);
                        force = c.force;
                        if !c.armed && !disarmed {
                            log::warn!("autopilot disarmed: zero thrust");
                        }
                        disarmed = !c.armed;
                        // Older replies update the thrust but do not answer this sensor.
                        if c.time_usec >= time_usec {
                            let next = if c.lockstep {
                                Phase::Lockstep
                            } else {
                                Phase::Free
                            };
                            if next != phase {
                                log::info!("t = {:.3} s: {:?} from now on", plant.time(), next);
                                phase = next;
                            }
                            answered = true;
                            // Without lockstep, keep the wall-clock pace: wait out the step.
                            if phase != Phase::Free {
                                break;
                            }
                        }
                    }
                    Ok((_, m)) => {
                        self.stats.received(m.message_name());
                        self.other(&m, &mut sensors, &mut out);
                        if !out.is_empty() && out.flush(&mut tx).is_err() {
                            outcome = Outcome::Disconnected;
                            break 'run;
                        }
                    }
                    Err(e) => {
                        if read_error(e).is_err() {
                            outcome = Outcome::Disconnected;
                            break 'run;
                        }
                    }
                }
                if Instant::now() >= step_start + wait {
                    break;
                }
            }
            if answered && replies_missing {
                self.crane.failsafe(Some(false), None);
                replies_missing = false;
            }
            match phase {
                Phase::Startup => self.stats.startup_steps += 1,
                Phase::Lockstep if !answered => {
                    self.stats.lockstep_timeouts += 1;
                    self.crane.failsafe(Some(true), None);
                    replies_missing = true;
                    log::warn!(
                        "t = {:.3} s: no HIL_ACTUATOR_CONTROLS within {:?}; stepping on with the last thrust",
                        plant.time(),
                        lockstep_timeout
                    );
                }
                _ => {}
            }
            if disarmed {
                self.stats.disarmed_steps += 1;
            }
            self.poll_weather();
            if self.crane.between_steps(&mut plant, &mut cfg) {
                self.hold.set_law(&cfg.weather);
            }
            let gust = self.hold.force_at(time_usec);
            plant.step(force, gust)?;
            self.crane.after_step(&mut plant, &mut tap)?;
            self.stats.steps += 1;
            self.stats.sim_seconds += cfg.sim.step;
        }
        // Gust samples belong to a run: the next one starts from calm.
        self.hold = GustHold::new(&cfg.weather);
        if outcome == Outcome::Disconnected {
            self.crane.failsafe(Some(true), None);
        }
        // Wall time of the run = time in the FMU + MAVLink encoding, writing and waiting.
        let wall = run_start.elapsed().as_secs_f64();
        self.stats.wall_seconds += wall;
        self.stats.fmu_seconds += plant.busy.as_secs_f64();
        self.stats.io_seconds += wall - plant.busy.as_secs_f64();
        self.stats.finish();
        log::info!(
            "run {run}: {} steps, {:.3} s simulated, real-time factor {:.1}",
            plant.steps(),
            plant.time(),
            self.stats.real_time_factor
        );
        Ok(Some((outcome, plant.finish()?)))
    }
}
