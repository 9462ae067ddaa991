//! The run loop, one for both modes: it takes links from a [`Links`] (the lockstep server's
//! connections, the real-time socket), and on each link runs the plant step by step. A step:
//! the pace (the link's), the sensor messages of the state out and the autopilot's messages in
//! (the link's), gust samples into the hold, the runs' start and end, then the plant step —
//! the ground station's changes, the thrust (the link's), the held gust, `doStep`, the
//! snapshot for telemetry — and the counters. What differs between the modes is only in the
//! link: where thrust and sensors come from and go to, and the pace.
//!
//! A run starts at the link's opening (`sim.start = "connect"`, and always in real time) or
//! when the autopilot arms (`"armed"`); between runs the plant rests at the initial state of a
//! fresh FMU instance while the sensors stream and the link goes on, so the autopilot never
//! loses its simulator. Each run has its own FMU instance.

use std::time::Instant;

use crate::config::{Config, Start};
use crate::fmu_host::{Fmu, HostError};
use crate::gcs::{Crane, Tap};
use crate::gust::{GustHold, Sample};
use crate::link::lockstep::Listener;
use crate::link::realtime::Socket;
use crate::link::weather::WeatherEndpoint;
use crate::link::{Events, Io, Link, LinkStep, Links, Terms};
use crate::plant::{Plant, Record};
use crate::sensors::AxisState;
use crate::tokens::{StatsRequest, StopToken};
use crate::wire::Stats;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It ran for `sim.duration`.
    Completed,
    /// The autopilot disarmed (`sim.start = "armed"`).
    Disarmed,
    /// The autopilot link closed or failed first.
    Disconnected,
    /// The loop's stop token (SIGINT/SIGTERM in `crane-bridge`).
    Stopped,
}

/// How a link's session ended.
enum SessionEnd {
    /// The autopilot closed the link (or never opened it).
    Closed,
    /// The stop token.
    Stopped,
    /// A run ended normally and the loop was asked to serve only one.
    Done,
}

/// A run in progress: its FMU instance, its configuration (with the ground station's values),
/// and when it started on the wall clock.
struct Run<'a> {
    number: u64,
    plant: Plant<'a>,
    tap: Tap,
    config: Config,
    started: Instant,
}

/// The PX4 SITL simulator: lockstep over TCP.
pub type Server = Loop<Listener>;
/// Wall-clock paced steps over UDP.
pub type Realtime = Loop<Socket>;

/// The loop over the links of one mode, and what lives longer than a link: the weather
/// endpoint, the gust hold, the counters, the ground-station handle.
pub struct Loop<L: Links> {
    links: L,
    terms: Terms,
    config: Config,
    weather: Option<WeatherEndpoint>,
    hold: GustHold,
    /// Whether a weather sample's clock (or a full hold) was already warned about.
    clock_warned: bool,
    /// Where the current (or last) run started on the link's clock, µs.
    run_offset_us: u64,
    /// What the link reported, to pass on.
    events: Events,
    pub stats: Stats,
    /// The ground-station side (a no-op without one).
    pub crane: Crane,
    /// Ends the serving (fresh: never set).
    pub stop: StopToken,
    /// Asks for the stats in the log (fresh: never set).
    pub stats_request: StatsRequest,
}

impl Server {
    /// Binds the autopilot link (and the weather endpoint, when configured).
    pub fn bind(config: &Config) -> Result<Server, String> {
        Loop::new(Listener::bind(config)?, config)
    }

    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.links.local_addr()
    }
}

impl Realtime {
    /// Binds the real-time link (and the weather endpoint, when configured).
    pub fn bind(config: &Config) -> Result<Realtime, String> {
        Loop::new(Socket::bind(config)?, config)
    }
}

impl<L: Links> Loop<L> {
    fn new(links: L, config: &Config) -> Result<Loop<L>, String> {
        let weather = WeatherEndpoint::from_config(config)?;
        Ok(Loop {
            terms: links.terms(),
            links,
            config: config.clone(),
            weather,
            hold: GustHold::new(&config.weather),
            clock_warned: false,
            run_offset_us: 0,
            events: Events::default(),
            stats: Stats::default(),
            crane: Crane::default(),
            stop: StopToken::default(),
            stats_request: StatsRequest::default(),
        })
    }

    /// Serves links until the stop token, or until one run has ended normally (its duration,
    /// or a disarm) when `once` (always in real time). `done` gets each run's number, how it
    /// ended and its record.
    pub fn serve(
        &mut self,
        fmu: &Fmu,
        once: bool,
        record: bool,
        mut done: impl FnMut(u64, Outcome, Option<Record>),
    ) -> Result<(), HostError> {
        let once = once || self.terms.single_run;
        loop {
            let link = loop {
                if self.stop.is_stopped() {
                    return Ok(());
                }
                if self.stats_request.take() {
                    log::info!("stats:\n{}", self.stats);
                }
                self.poll_weather();
                match self.links.accept() {
                    Ok(Some(link)) => break link,
                    Ok(None) => {}
                    Err(e) => {
                        return Err(HostError {
                            fmu: fmu.name().into(),
                            function: "autopilot link".into(),
                            status: None,
                            message: e.to_string(),
                        })
                    }
                }
            };
            let ended = self.session(fmu, link, record, once, &mut done);
            // However the session ended, no instance runs any more.
            self.crane.ended();
            match ended? {
                SessionEnd::Closed if !self.terms.single_run => {}
                _ => return Ok(()),
            }
        }
    }

    /// The link's reports to the ground station and the gust hold.
    fn pass_on_events(&mut self) {
        let e = std::mem::take(&mut self.events);
        if e.link_lost.is_some() || e.stale_thrust.is_some() {
            self.crane.failsafe(e.link_lost, e.stale_thrust);
        }
        for s in e.samples {
            self.take_sample(s, true);
        }
    }

    fn poll_weather(&mut self) {
        let Some(w) = &self.weather else { return };
        let mut samples = Vec::new();
        w.poll(&self.config.site, &mut self.stats, |s| samples.push(s));
        for s in samples {
            self.take_sample(s, false);
        }
    }

    /// A gust sample into the hold, on the hold's clock; `from_link`: stamped on the link's.
    fn take_sample(&mut self, s: Sample, from_link: bool) {
        let time_usec = if self.terms.gusts_on_arrival {
            // A sample applies on arrival, whatever its time_usec says.
            0
        } else if from_link {
            // Stamped on the link's clock (PX4's); the hold runs on the run's.
            s.time_usec.saturating_sub(self.run_offset_us)
        } else {
            // A sample stamped beyond two run lengths is on another clock (Unix time, boot
            // time).
            let far = self.config.time_usec(2.0 * self.config.sim.duration);
            if s.time_usec > far && !self.clock_warned {
                log::warn!(
                    "weather sample stamped {} µs, far beyond this run (time_usec {} at t = 0): is the source on simulated time?",
                    s.time_usec,
                    self.config.sim.clock_start_us
                );
                self.clock_warned = true;
            }
            s.time_usec
        };
        if !self.hold.push(Sample { time_usec, ..s }) && !self.clock_warned {
            log::warn!("too many gust samples waiting: dropping new ones");
            self.clock_warned = true;
        }
    }

    /// The stats with the run in progress counted so far (a stats request during a run).
    fn live_stats(&self, run: Option<&Run>) -> Stats {
        let mut s = self.stats.clone();
        if let Some(r) = run {
            s.add_run_time(
                r.started.elapsed().as_secs_f64(),
                r.plant.busy.as_secs_f64(),
            );
        }
        s
    }

    /// A fresh instance with the values in force, and the state it rests in (logged with what
    /// the plant waits for).
    fn resting_state(&self, fmu: &Fmu, until: &str) -> Result<AxisState, HostError> {
        let mut cfg = self.config.clone();
        self.crane.overlay(&mut cfg);
        let mut plant = Plant::start(fmu, &cfg, self.terms.period, "rest", false)?;
        let state = plant.state()?;
        plant.finish()?;
        log::info!(
            "plant resting at the initial state of a fresh instance until the autopilot {until}"
        );
        Ok(state)
    }

    /// Starts run `self.stats.runs + 1` at the link's step `k`.
    fn start_run<'a>(
        &mut self,
        fmu: &'a Fmu,
        record: bool,
        k: u64,
        why: &str,
    ) -> Result<Run<'a>, HostError> {
        self.stats.runs += 1;
        let number = self.stats.runs;
        let mut cfg = self.config.clone();
        // The values in force from the ground station are this run's start values.
        self.crane.prepare(&mut cfg);
        self.hold.set_law(&cfg.weather);
        let mut plant = Plant::start(
            fmu,
            &cfg,
            self.terms.period,
            &format!("run{number}"),
            record,
        )?;
        let tap = self.crane.attach(&mut plant)?;
        self.run_offset_us = self.terms.time_us(k);
        log::info!(
            "run {number} started at time_usec {} ({why})",
            cfg.sim.clock_start_us + self.run_offset_us
        );
        Ok(Run {
            number,
            plant,
            tap,
            config: cfg,
            started: Instant::now(),
        })
    }

    /// One step of a run: the ground station's changes, the thrust the link has for it, the
    /// held gust, the FMU's step, the snapshot for telemetry, the counters.
    fn step_run(
        &mut self,
        r: &mut Run,
        link: &mut L::Link,
        warned_disarmed: &mut bool,
    ) -> Result<(), HostError> {
        if self
            .crane
            .between_steps(&mut r.plant, &r.tap, &mut r.config)
        {
            self.hold.set_law(&r.config.weather);
        }
        let io = &mut Io {
            stats: &mut self.stats,
            events: &mut self.events,
        };
        let force = link.force(&r.config, r.plant.time(), io);
        self.pass_on_events();
        if link.armed() == Some(false) {
            if !*warned_disarmed {
                log::warn!("autopilot disarmed: zero thrust");
                *warned_disarmed = true;
            }
            self.stats.disarmed_steps += 1;
        } else {
            *warned_disarmed = false;
        }
        let gust_at = if self.terms.gusts_on_arrival {
            u64::MAX
        } else {
            r.config.sim.clock_start_us + self.terms.time_us(r.plant.steps())
        };
        r.plant.step(force, self.hold.force_at(gust_at))?;
        self.crane.after_step(&mut r.plant, &mut r.tap)?;
        self.stats.steps += 1;
        self.stats.sim_seconds += self.terms.period;
        Ok(())
    }

    /// Ends a run: its figures counted, its instance terminated, its record handed to `done`.
    fn end_run(
        &mut self,
        run: Run,
        outcome: Outcome,
        done: &mut impl FnMut(u64, Outcome, Option<Record>),
    ) -> Result<(), HostError> {
        // Gust samples belong to a run: the next one starts from calm.
        self.hold = GustHold::new(&self.config.weather);
        if outcome == Outcome::Disconnected {
            self.crane.failsafe(Some(true), None);
        }
        let wall = run.started.elapsed().as_secs_f64();
        self.stats.add_run_time(wall, run.plant.busy.as_secs_f64());
        let n = run.number;
        log::info!(
            "run {n}: {} steps, {:.3} s simulated, real-time factor {:.2}",
            run.plant.steps(),
            run.plant.time(),
            if wall > 0.0 {
                run.plant.time() / wall
            } else {
                0.0
            }
        );
        let record = run.plant.finish();
        self.crane.ended();
        match outcome {
            Outcome::Completed => log::info!("run {n} completed"),
            Outcome::Disarmed => log::info!("run {n} ended: disarmed"),
            Outcome::Disconnected => {
                log::warn!("autopilot link lost during run {n}; waiting for a new connection")
            }
            Outcome::Stopped => log::info!("run {n} stopped"),
        }
        done(n, outcome, record?);
        Ok(())
    }

    /// Waits for the link to open (lockstep: the autopilot's HEARTBEAT), the weather and the
    /// tokens looked after meanwhile.
    fn open(&mut self, link: &mut L::Link) -> Result<(), SessionEnd> {
        loop {
            if self.stop.is_stopped() {
                return Err(SessionEnd::Stopped);
            }
            if self.stats_request.take() {
                log::info!("stats:\n{}", self.stats);
            }
            self.poll_weather();
            let opened = link.open(&mut Io {
                stats: &mut self.stats,
                events: &mut self.events,
            });
            self.pass_on_events();
            match opened {
                Ok(true) => return Ok(()),
                Ok(false) => {}
                Err(_) => {
                    log::info!("the connection closed before the autopilot's heartbeat");
                    return Err(SessionEnd::Closed);
                }
            }
        }
    }

    /// One link: its opening, its runs, and the resting plant between them.
    fn session(
        &mut self,
        fmu: &Fmu,
        mut link: L::Link,
        record: bool,
        once: bool,
        done: &mut impl FnMut(u64, Outcome, Option<Record>),
    ) -> Result<SessionEnd, HostError> {
        if let Err(end) = self.open(&mut link) {
            return Ok(end);
        }
        // The run, and the state the plant rests in between runs: a fresh instance's, under
        // its gravity (with a run from the start, that run's initial state until it ends).
        let mut run: Option<Run> = None;
        let mut rest = match self.terms.start {
            Start::Connect => {
                let mut r = self.start_run(fmu, record, 0, "connected")?;
                let initial = r.plant.state()?;
                run = Some(r);
                initial
            }
            Start::Armed => self.resting_state(fmu, "arms")?,
        };
        // May an arming start a run? Not until the autopilot has been seen disarmed after a
        // run that ended armed (its duration ran out).
        let mut may_start = true;
        // The link's clock: steps since it opened.
        let mut k: u64 = 0;
        let mut warned_disarmed = false;
        let end = loop {
            if self.stop.is_stopped() {
                break SessionEnd::Stopped;
            }
            if self.stats_request.take() {
                log::info!("stats:\n{}", self.live_stats(run.as_ref()));
            }
            link.pace(k, &self.stop);
            let state = match run.as_mut() {
                Some(r) => r.plant.state()?,
                None => rest,
            };
            let time_us = self.terms.time_us(k);
            let step = LinkStep {
                time_us,
                time_usec: self.config.sim.clock_start_us + time_us,
                state: &state,
                config: run.as_ref().map_or(&self.config, |r| &r.config),
                running: run.is_some(),
            };
            let exchanged = link.exchange(
                &step,
                &mut Io {
                    stats: &mut self.stats,
                    events: &mut self.events,
                },
            );
            self.pass_on_events();
            if exchanged.is_err() {
                break SessionEnd::Closed;
            }
            self.poll_weather();
            if self.terms.start == Start::Armed {
                let armed = link.armed() == Some(true);
                if !armed {
                    may_start = true;
                }
                match run.take() {
                    None if armed && may_start => {
                        run = Some(self.start_run(fmu, record, k, "armed")?);
                        link.reanchor();
                    }
                    Some(r) if !armed => {
                        self.end_run(r, Outcome::Disarmed, done)?;
                        if once {
                            return Ok(SessionEnd::Done);
                        }
                        rest = self.resting_state(fmu, "arms")?;
                        link.reanchor();
                    }
                    r => run = r,
                }
            }
            match run.as_mut() {
                Some(r) => {
                    self.step_run(r, &mut link, &mut warned_disarmed)?;
                    link.stepped(&mut self.stats);
                }
                None => self.stats.rest_steps += 1,
            }
            if let Some(r) = run.take_if(|r| r.plant.steps() >= self.terms.run_steps) {
                self.end_run(r, Outcome::Completed, done)?;
                if once {
                    return Ok(SessionEnd::Done);
                }
                // An autopilot still armed must disarm before the next run.
                may_start = false;
                let until = match self.terms.start {
                    Start::Armed => "disarms and arms again",
                    Start::Connect => "reconnects",
                };
                rest = self.resting_state(fmu, until)?;
                link.reanchor();
            }
            k += 1;
        };
        if let Some(r) = run {
            let outcome = match end {
                SessionEnd::Stopped => Outcome::Stopped,
                _ => Outcome::Disconnected,
            };
            self.end_run(r, outcome, done)?;
        } else if matches!(end, SessionEnd::Closed) {
            log::info!("the autopilot closed the link between runs; waiting for a new connection");
        }
        Ok(end)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WindMode;
    use crate::link::realtime::UdpLink;

    /// A mode's terms without any link (what the gust clock needs).
    struct NoLinks(Terms);

    impl Links for NoLinks {
        type Link = UdpLink;

        fn terms(&self) -> Terms {
            self.0
        }

        fn accept(&mut self) -> std::io::Result<Option<UdpLink>> {
            Ok(None)
        }
    }

    fn config() -> Config {
        let mut c = Config::default();
        c.weather.listen.clear();
        // The force read back is the sample's value.
        c.weather.mode = WindMode::Force;
        c
    }

    const LOCKSTEP: Terms = Terms {
        period: 0.004,
        run_steps: 100,
        start: Start::Connect,
        gusts_on_arrival: false,
        single_run: false,
    };

    #[test]
    fn in_lockstep_gust_samples_hold_on_the_run_s_clock_whichever_clock_they_came_on() {
        let c = config();
        let mut lp = Loop::new(NoLinks(LOCKSTEP), &c).unwrap();
        let t0 = c.sim.clock_start_us;
        // The run started 1 s into the link's life.
        lp.run_offset_us = 1_000_000;
        // From the autopilot: on the link's clock, 8 ms into the run.
        lp.take_sample(
            Sample {
                time_usec: t0 + 1_000_000 + 8_000,
                wind: [3.0, 0.0],
            },
            true,
        );
        // From the weather endpoint: on the run's clock, 4 ms into it.
        lp.take_sample(
            Sample {
                time_usec: t0 + 4_000,
                wind: [2.0, 0.0],
            },
            false,
        );
        assert_eq!(lp.hold.force_at(t0), [0.0, 0.0]);
        assert_eq!(lp.hold.force_at(t0 + 4_000), [2.0, 0.0]);
        assert_eq!(lp.hold.force_at(t0 + 7_999), [2.0, 0.0]);
        assert_eq!(lp.hold.force_at(t0 + 8_000), [3.0, 0.0]);
    }

    #[test]
    fn in_real_time_gust_samples_apply_on_arrival_whatever_their_stamp() {
        let c = config();
        let terms = Terms {
            gusts_on_arrival: true,
            single_run: true,
            ..LOCKSTEP
        };
        let mut lp = Loop::new(NoLinks(terms), &c).unwrap();
        lp.run_offset_us = 1_000_000;
        lp.take_sample(
            Sample {
                time_usec: u64::MAX - 1,
                wind: [4.0, 0.0],
            },
            false,
        );
        assert_eq!(lp.hold.force_at(0), [4.0, 0.0]);
        lp.take_sample(
            Sample {
                time_usec: 7,
                wind: [-1.0, 0.0],
            },
            true,
        );
        assert_eq!(lp.hold.force_at(0), [-1.0, 0.0]);
    }
}
