//! The bridge as PX4's simulator (the role Gazebo plays for PX4 SITL): a TCP server, with
//! TCP_NODELAY, that waits for the autopilot's HEARTBEAT, then each step sends the sensor
//! messages of the airship's state and takes the one HIL_ACTUATOR_CONTROLS that answers them.
//!
//! The link has its own clock (`time_usec` of HIL_SENSOR, which PX4 takes as its clock): it
//! only moves forward, over every run of the connection (the runs and the rests between them
//! are the run loop's, [`crate::run`]). The link is closed only on exit.
//!
//! Until the first HIL_ACTUATOR_CONTROLS (PX4 sends none before it has booted on the sensor
//! stream) each step waits at most `sim.startup_wait` for it, then steps with zero thrust: real
//! time pace. From the first reply with the lockstep flag on, strict lockstep; without the flag,
//! wall-clock pace with the latest controls. `sim.speed` paces the whole link on the wall clock.

use std::io::ErrorKind;
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    HilActuatorControlsFlags, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
    HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA, MINOR_MAVLINK_VERSION,
};
use mavlink::Message;

use crate::config::{parse_addr, Config};
use crate::thrust;
use crate::tokens::StopToken;
use crate::wire::framer::Framer;
use crate::wire::frames::{Outbox, SpinRead};

use super::sensor_stream::SensorStream;
use super::{other_message, sleep_until, Closed, Io, Link, LinkStep, Links, Terms};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No HIL_ACTUATOR_CONTROLS yet.
    Startup,
    Lockstep,
    /// Replies without the lockstep flag: wall-clock pace.
    Free,
}

/// Timeouts are no error; a closed or failed link ends the run.
fn read_error(e: std::io::Error) -> Result<(), Closed> {
    match e.kind() {
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted => Ok(()),
        ErrorKind::UnexpectedEof => Err(Closed),
        _ => {
            log::warn!("autopilot link: {e}");
            Err(Closed)
        }
    }
}

/// `sim.speed`: the link's steps held to a pace on the wall clock, against absolute deadlines
/// (no drift); after a stall of more than [`Pace::SLIP`] it picks up from now instead of
/// racing to catch up.
struct Pace {
    /// Wall seconds per link step; 0: unpaced.
    per_step: f64,
    anchor: Option<(Instant, u64)>,
}

impl Pace {
    const SLIP: Duration = Duration::from_millis(250);

    fn new(config: &Config) -> Pace {
        let s = config.sim.speed;
        Pace {
            per_step: if s > 0.0 { config.sim.step / s } else { 0.0 },
            anchor: None,
        }
    }

    fn wait(&mut self, k: u64, stop: &StopToken) {
        if self.per_step == 0.0 {
            return;
        }
        let now = Instant::now();
        let (t0, k0) = *self.anchor.get_or_insert((now, k));
        // `sim.speed` ≥ 0.001 (checked): a step waits at most 1000 s, representable.
        let due = t0 + Duration::from_secs_f64((k - k0) as f64 * self.per_step);
        if now
            .checked_duration_since(due)
            .is_some_and(|late| late > Self::SLIP)
        {
            self.anchor = Some((now, k));
            return;
        }
        sleep_until(due, stop);
    }
}

/// The server's socket: where PX4 connects.
pub struct Listener {
    config: Config,
    listener: TcpListener,
}

impl Listener {
    /// Binds `autopilot.listen`.
    pub fn bind(config: &Config) -> Result<Listener, String> {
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
        Ok(Listener {
            config: config.clone(),
            listener,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }
}

impl Links for Listener {
    type Link = Connection;

    fn terms(&self) -> Terms {
        let c = &self.config;
        Terms {
            period: c.sim.step,
            run_steps: c.steps(),
            start: c.sim.start,
            gusts_on_arrival: false,
            single_run: false,
        }
    }

    fn accept(&mut self) -> std::io::Result<Option<Connection>> {
        match self.listener.accept() {
            Ok((stream, peer)) => {
                log::info!("autopilot connected from {peer}");
                Connection::new(&self.config, stream).map(Some)
            }
            Err(e) => {
                if e.kind() != ErrorKind::WouldBlock {
                    log::warn!("accept: {e}");
                }
                std::thread::sleep(Duration::from_millis(10));
                Ok(None)
            }
        }
    }
}

/// One connection to the autopilot: the framing, the sensor stream and the state of lockstep.
pub struct Connection {
    config: Config,
    rx: Framer<SpinRead>,
    tx: TcpStream,
    out: Outbox,
    sensors: SensorStream,
    phase: Phase,
    read_timeout: Duration,
    /// Until when the autopilot may take to send its HEARTBEAT.
    give_up: Instant,
    pace: Pace,
    /// The latest HIL_ACTUATOR_CONTROLS (the thrust is computed from it at each step).
    controls: Option<HIL_ACTUATOR_CONTROLS_DATA>,
    /// Lockstep replies stopped coming (a failsafe the ground station sees).
    replies_missing: bool,
}

impl Connection {
    fn new(config: &Config, stream: TcpStream) -> std::io::Result<Connection> {
        // Without TCP_NODELAY every small reply waits for Nagle's timer: ~0.5× real time.
        stream.set_nodelay(true)?;
        stream.set_nonblocking(false)?;
        let tx = stream.try_clone()?;
        // A peer that stops reading must not block the bridge for ever.
        stream.set_write_timeout(Some(Duration::from_secs_f64(config.sim.link_timeout)))?;
        // The handshake reads in short slices (the loop looks at its tokens in between).
        let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
        Ok(Connection {
            config: config.clone(),
            rx: Framer::new(SpinRead(stream)),
            tx,
            out: Outbox::new(config.sim.system_id, config.sim.component_id),
            sensors: SensorStream::new(&config.site, &config.sensors, config.sim.step),
            phase: Phase::Startup,
            read_timeout: Duration::ZERO,
            give_up: Instant::now() + Duration::from_secs_f64(config.sim.link_timeout),
            pace: Pace::new(config),
            controls: None,
            replies_missing: false,
        })
    }

    /// A message that is not the reply: commands, gust samples from the link (when enabled).
    fn other(&mut self, m: &MavMessage, io: &mut Io) {
        if let Some(answer) = other_message(m, &self.config, &mut self.sensors, io.events) {
            self.out.push(&answer, io.stats);
        }
    }

    /// Reads until the HIL_ACTUATOR_CONTROLS that answers the sensors stamped `time_usec`
    /// (sent at `step_start`) or until the phase's wait is over; whether it came.
    fn await_reply(
        &mut self,
        time_usec: u64,
        step_start: Instant,
        t_link: f64,
        io: &mut Io,
    ) -> Result<bool, Closed> {
        let lockstep_timeout = Duration::from_secs_f64(self.config.sim.lockstep_timeout);
        let startup_wait = Duration::from_secs_f64(self.config.startup_wait());
        let step = Duration::from_secs_f64(self.config.sim.step);
        let mut answered = false;
        // At least one read per step, even with a zero wait; the wait depends on the phase,
        // which a reply may change.
        loop {
            let wait = match self.phase {
                Phase::Lockstep => lockstep_timeout,
                Phase::Startup => startup_wait,
                Phase::Free => step,
            };
            let left = (step_start + wait).saturating_duration_since(Instant::now());
            // One syscall less per step while the timeout stays the same (lockstep).
            let want = if self.phase == Phase::Lockstep {
                wait
            } else {
                left.max(Duration::from_micros(1))
            };
            if want != self.read_timeout {
                let _ = self.tx.set_read_timeout(Some(want));
                self.read_timeout = want;
            }
            match self.rx.read(&mut io.stats.dropped) {
                Ok((_, MavMessage::HIL_ACTUATOR_CONTROLS(m))) => {
                    io.stats.received("HIL_ACTUATOR_CONTROLS");
                    let lockstep = m
                        .flags
                        .contains(HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP);
                    let stamp = m.time_usec;
                    // Older replies update the controls but do not answer this sensor.
                    self.controls = Some(m);
                    if stamp >= time_usec {
                        let next = if lockstep {
                            Phase::Lockstep
                        } else {
                            Phase::Free
                        };
                        if next != self.phase {
                            log::info!("link t = {t_link:.3} s: {next:?} from now on");
                            self.phase = next;
                        }
                        answered = true;
                        // Without lockstep, keep the wall-clock pace: wait out the step.
                        if self.phase != Phase::Free {
                            break;
                        }
                    }
                }
                Ok((_, m)) => {
                    io.stats.received(m.message_name());
                    self.other(&m, io);
                    if !self.out.is_empty() && self.out.flush(&mut self.tx).is_err() {
                        return Err(Closed);
                    }
                }
                Err(e) => read_error(e)?,
            }
            if Instant::now() >= step_start + wait {
                break;
            }
        }
        Ok(answered)
    }
}

impl Link for Connection {
    /// Waits (at most `sim.link_timeout` in all) for the autopilot's HEARTBEAT, answering
    /// commands meanwhile.
    fn open(&mut self, io: &mut Io) -> Result<bool, Closed> {
        if Instant::now() > self.give_up {
            log::warn!(
                "no HEARTBEAT within {} s: closing the connection",
                self.config.sim.link_timeout
            );
            return Err(Closed);
        }
        match self.rx.read(&mut io.stats.dropped) {
            Ok((h, MavMessage::HEARTBEAT(hb))) => {
                io.stats.received("HEARTBEAT");
                log::info!(
                    "autopilot heartbeat: system {} component {}, {:?}, {:?}",
                    h.system_id,
                    h.component_id,
                    hb.autopilot,
                    hb.mavtype
                );
                io.events.link_lost = Some(false);
                // A simulator heartbeat, as Gazebo sends (PX4 ignores it; tools like to see
                // one); it goes with the first sensors.
                self.out.push(
                    &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: 0,
                        mavtype: MavType::MAV_TYPE_GENERIC,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                        base_mode: MavModeFlag::empty(),
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: MINOR_MAVLINK_VERSION,
                    }),
                    io.stats,
                );
                Ok(true)
            }
            Ok((_, m)) => {
                io.stats.received(m.message_name());
                self.other(&m, io);
                self.out.flush(&mut self.tx).map_err(|_| Closed)?;
                Ok(false)
            }
            Err(e) => read_error(e).map(|()| false),
        }
    }

    fn pace(&mut self, k: u64, stop: &StopToken) {
        self.pace.wait(k, stop);
    }

    fn exchange(&mut self, step: &LinkStep, io: &mut Io) -> Result<(), Closed> {
        let step_start = Instant::now();
        let t_link = step.time_us as f64 * 1e-6;
        // Message rates run on the link's clock: they go on across runs.
        self.sensors.push_step(step, &mut self.out, io.stats);
        self.out.flush(&mut self.tx).map_err(|_| Closed)?;
        let answered = self.await_reply(step.time_usec, step_start, t_link, io)?;
        if answered && self.replies_missing {
            io.events.link_lost = Some(false);
            self.replies_missing = false;
        }
        match self.phase {
            Phase::Startup => io.stats.startup_steps += 1,
            Phase::Lockstep if !answered => {
                io.stats.lockstep_timeouts += 1;
                // Once per outage (each step of it is counted).
                if !self.replies_missing {
                    io.events.link_lost = Some(true);
                    self.replies_missing = true;
                    log::warn!(
                        "link t = {t_link:.3} s: no HIL_ACTUATOR_CONTROLS within {} s; stepping on {} until replies come back",
                        self.config.sim.lockstep_timeout,
                        if step.running { "with the last thrust" } else { "(plant resting)" }
                    );
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn armed(&self) -> Option<bool> {
        self.controls.as_ref().map(thrust::armed)
    }

    fn force(&mut self, config: &Config, _t: f64, _: &mut Io) -> [f64; 2] {
        self.controls
            .as_ref()
            .map_or([0.0; 2], |m| thrust::from_hil(&config.thrust, m).force)
    }

    fn reanchor(&mut self) {
        self.pace.anchor = None;
    }
}
