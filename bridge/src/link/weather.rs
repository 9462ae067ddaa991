//! The weather endpoint: a UDP socket of its own on which WIND_COV and WIND samples arrive
//! (from `gust-source` or a real weather station); anything else is counted and ignored.

use std::net::UdpSocket;

use crate::config::{parse_addr, Site};
use crate::gust::{sample, Sample};

use super::frames::drain_udp;
use super::Stats;

pub struct WeatherEndpoint {
    socket: UdpSocket,
}

impl WeatherEndpoint {
    pub fn bind(listen: &str) -> Result<WeatherEndpoint, String> {
        let addr = parse_addr("weather.listen", listen)?;
        let socket = UdpSocket::bind(addr).map_err(|e| format!("weather endpoint {addr}: {e}"))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| format!("weather endpoint {addr}: {e}"))?;
        log::info!(
            "weather endpoint listening on udp {}",
            socket.local_addr().map_err(|e| e.to_string())?
        );
        Ok(WeatherEndpoint { socket })
    }

    /// Every gust sample waiting on the socket.
    pub fn poll(&self, site: &Site, stats: &mut Stats, mut each: impl FnMut(Sample)) {
        drain_udp(&self.socket, stats, |_, _, msg| {
            if let Some(s) = sample(site, &msg) {
                each(s);
            }
        });
    }
}
