//! Wall-clock mode over UDP: steps paced at `realtime.rate`, thruster commands from
//! ACTUATOR_OUTPUT_STATUS or SERVO_OUTPUT_RAW (the last one held), thrust to zero when the last
//! command is older than `thrust.stale_after`, sensor messages to the autopilot's address, and
//! every step that finished after its deadline counted as an overrun. Gust samples apply as
//! they arrive. One socket, one run.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crate::config::{parse_addr, Config, Start};
use crate::thrust;
use crate::tokens::StopToken;
use crate::wire::frames::{bind_udp, drain_udp, Outbox};
use crate::wire::Stats;

use super::sensor_stream::SensorStream;
use super::{other_message, sleep_until, Closed, Io, Link, LinkStep, Links, Terms};

/// The real-time socket: its one link, until the run loop takes it.
pub struct Socket {
    terms: Terms,
    link: Option<UdpLink>,
}

impl Socket {
    /// Binds `realtime.listen`.
    pub fn bind(config: &Config) -> Result<Socket, String> {
        let socket = bind_udp("realtime.listen", &config.realtime.listen, "real-time link")?;
        let send_to = if config.realtime.send_to.is_empty() {
            None
        } else {
            Some(parse_addr("realtime.send_to", &config.realtime.send_to)?)
        };
        let period = 1.0 / config.realtime.rate;
        let terms = Terms {
            period,
            run_steps: (config.sim.duration * config.realtime.rate)
                .round()
                .max(1.0) as u64,
            start: Start::Connect,
            gusts_on_arrival: true,
            single_run: true,
        };
        let link = UdpLink {
            socket,
            send_to,
            peer: send_to,
            out: Outbox::new(config.sim.system_id, config.sim.component_id),
            sensors: SensorStream::new(&config.site, &config.sensors, period),
            period,
            start: None,
            deadline: Instant::now(),
            command: None,
            stale: false,
        };
        Ok(Socket {
            terms,
            link: Some(link),
        })
    }
}

impl Links for Socket {
    type Link = UdpLink;

    fn terms(&self) -> Terms {
        self.terms
    }

    fn accept(&mut self) -> std::io::Result<Option<UdpLink>> {
        Ok(self.link.take())
    }
}

/// The link over UDP: whoever sends commands gets the sensors (or `realtime.send_to`).
pub struct UdpLink {
    socket: UdpSocket,
    send_to: Option<SocketAddr>,
    /// Where the sensor messages go: `send_to`, else the last sender.
    peer: Option<SocketAddr>,
    out: Outbox,
    sensors: SensorStream,
    /// Wall (and simulated) seconds per step.
    period: f64,
    /// The wall-clock time of step 0.
    start: Option<Instant>,
    /// This step's.
    deadline: Instant,
    /// The latest thruster command: its force and when it came.
    command: Option<([f64; 2], Instant)>,
    /// Whether the commands are stale (thrust zero).
    stale: bool,
}

impl Link for UdpLink {
    fn open(&mut self, _: &mut Io) -> Result<bool, Closed> {
        Ok(true)
    }

    fn pace(&mut self, k: u64, stop: &StopToken) {
        let start = *self.start.get_or_insert_with(Instant::now);
        self.deadline = start + Duration::from_secs_f64(k as f64 * self.period);
        sleep_until(self.deadline, stop);
    }

    fn exchange(&mut self, step: &LinkStep, io: &mut Io) -> Result<(), Closed> {
        let learn = self.send_to.is_none();
        let (peer, command, sensors) = (&mut self.peer, &mut self.command, &mut self.sensors);
        let mut answers = Vec::new();
        drain_udp(&self.socket, io.stats, |from, _, msg| {
            if learn {
                *peer = Some(from);
            }
            if let Some(f) = thrust::from_realtime(&step.config.thrust, &msg) {
                *command = Some((f, Instant::now()));
            } else if let Some(answer) = other_message(&msg, step.config, sensors, io.events) {
                answers.push(answer);
            }
        });
        for answer in answers {
            self.out.push(&answer, io.stats);
        }
        self.sensors.push_step(step, &mut self.out, io.stats);
        let datagram = self.out.take();
        if let Some(to) = self.peer {
            if let Err(e) = self.socket.send_to(&datagram, to) {
                log::debug!("real-time link: send to {to}: {e}");
            }
        }
        Ok(())
    }

    fn armed(&self) -> Option<bool> {
        None
    }

    fn force(&mut self, config: &Config, t: f64, io: &mut Io) -> [f64; 2] {
        let stale_after = Duration::from_secs_f64(config.thrust.stale_after);
        match self.command {
            Some((f, at)) if at.elapsed() <= stale_after => {
                if self.stale {
                    log::info!("t = {t:.2} s: thruster commands back");
                    io.events.stale_thrust = Some(false);
                    self.stale = false;
                }
                f
            }
            Some(_) => {
                if !self.stale {
                    io.stats.stale_commands += 1;
                    log::warn!(
                        "t = {t:.2} s: no thruster command for {stale_after:?}: thrust set to zero"
                    );
                    io.events.stale_thrust = Some(true);
                    self.stale = true;
                }
                [0.0; 2]
            }
            None => [0.0; 2],
        }
    }

    fn stepped(&mut self, stats: &mut Stats) {
        let now = Instant::now();
        // From the step's scheduled start to its end: the figure the deadline is about.
        let took = now.saturating_duration_since(self.deadline).as_secs_f64();
        stats.worst_step = stats.worst_step.max(took);
        // Missed: this step ended after the next one should have started.
        if now > self.deadline + Duration::from_secs_f64(self.period) {
            stats.overruns += 1;
        }
    }
}
