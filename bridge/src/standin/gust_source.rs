//! `gust-source`: a weather station sending the scenario's Ricker gust as WIND_COV to the
//! bridge's weather endpoint. By default the whole series at once, each sample stamped with its
//! simulated `time_usec` (the bridge holds each from its time on, so a lockstep run far faster
//! than real time still sees every sample in time); with `realtime`, one sample per period on
//! the wall clock.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crane_model::params::Gust;
use mavlink::dialects::ardupilotmega::MavComponent;

use crate::config::Config;
use crate::wire::frames::Outbox;
use crate::wire::Stats;

#[derive(Clone, Debug)]
pub struct Options {
    pub to: SocketAddr,
    /// Site, clock, duration and the weather mode: the bridge's config.
    pub config: Config,
    pub gust: Gust,
    /// The direction the gust pushes along, rad from the airship's axis towards port.
    pub direction: f64,
    /// Samples per simulated second.
    pub rate: f64,
    pub realtime: bool,
}

/// Frames per datagram when sending the series at once: ~2 KB, well under any MTU limit here.
const FRAMES_PER_DATAGRAM: usize = 40;

/// Sends the series; returns the number of samples.
pub fn send(o: &Options) -> Result<u64, String> {
    let cfg = &o.config;
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let mut out = Outbox::new(
        cfg.sim.system_id,
        MavComponent::MAV_COMP_ID_PERIPHERAL as u8,
    );
    let mut stats = Stats::default();
    let n = (cfg.sim.duration * o.rate).round() as u64;
    let start = Instant::now();
    for j in 0..=n {
        let t = j as f64 / o.rate;
        let time_usec = cfg.time_usec(t);
        out.push(
            &super::gust_sample(&cfg.site, &cfg.weather, &o.gust, o.direction, t, time_usec),
            &mut stats,
        );
        if o.realtime {
            if let Some(wait) =
                (start + Duration::from_secs_f64(t)).checked_duration_since(Instant::now())
            {
                std::thread::sleep(wait);
            }
        } else if !(j as usize + 1).is_multiple_of(FRAMES_PER_DATAGRAM) && j != n {
            continue;
        }
        socket
            .send_to(&out.take(), o.to)
            .map_err(|e| format!("send to {}: {e}", o.to))?;
        if !o.realtime {
            // Give the receiver's buffer time to drain.
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(n + 1)
}
