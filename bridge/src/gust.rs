//! Gust telemetry to the gust force on the airship: the horizontal wind in the airship's axes
//! (x along it, y across it to port) from WIND_COV or WIND, the drag law with a surge and a sway
//! area (or a direct force), and sample-and-hold on simulated time, so a lockstep run does not
//! depend on when a datagram happened to arrive. The planar model uses the x component.

use std::collections::VecDeque;

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::config::{Site, Weather, WindMode};

/// F = ½ ρ C_d A |v| v: the drag of a wind speed v (m/s) along the axis, N.
pub fn drag_force(w: &Weather, v: f64) -> f64 {
    0.5 * w.air_density * w.drag_coefficient * w.reference_area * v.abs() * v
}

/// The wind speed whose drag is `force` (inverse of [`drag_force`]).
pub fn wind_for_force(w: &Weather, force: f64) -> f64 {
    let k = 0.5 * w.air_density * w.drag_coefficient * w.reference_area;
    force.signum() * (force.abs() / k).sqrt()
}

/// F_i = ½ ρ C_d A_i |v| v_i, i = x (surge area) and y (sway area), |v| the horizontal wind
/// speed: the drag of a wind v in the airship's axes, N. Along the axis alone it is
/// [`drag_force`] exactly (|v| is then |v_x|).
pub fn drag_forces(w: &Weather, v: [f64; 2]) -> [f64; 2] {
    let speed = v[0].hypot(v[1]);
    let k = 0.5 * w.air_density * w.drag_coefficient;
    [
        k * w.reference_area * speed * v[0],
        k * w.sway_area * speed * v[1],
    ]
}

/// The wind whose drag is `force` (inverse of [`drag_forces`]): with q_i = F_i / k_i,
/// |v|² = |q| and v_i = q_i / |v|; along the axis alone it is [`wind_for_force`].
pub fn wind_for_forces(w: &Weather, force: [f64; 2]) -> [f64; 2] {
    if force[1] == 0.0 {
        return [wind_for_force(w, force[0]), 0.0];
    }
    let k = 0.5 * w.air_density * w.drag_coefficient;
    let q = [
        force[0] / (k * w.reference_area),
        force[1] / (k * w.sway_area),
    ];
    let speed = q[0].hypot(q[1]).sqrt();
    [q[0] / speed, q[1] / speed]
}

/// A sample of a gust message: from which `time_usec` it applies (0: at once, for WIND, which
/// carries no time) and the value in the airship's axes, (along, across to port) (m/s, or N in
/// force mode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub time_usec: u64,
    pub wind: [f64; 2],
}

/// The gust sample a message carries, if it is one: WIND_COV's north/east wind, or WIND's
/// speed and the direction it comes from. Non-finite values are no sample.
pub fn sample(site: &Site, msg: &MavMessage) -> Option<Sample> {
    let s = match msg {
        MavMessage::WIND_COV(w) => {
            let (x, y) = site.axes(f64::from(w.wind_x), f64::from(w.wind_y));
            Sample {
                time_usec: w.time_usec,
                wind: [x, y],
            }
        }
        MavMessage::WIND(w) => {
            // `direction` is where the wind comes from: it blows towards direction + 180°.
            let (s, c) = f64::from(w.direction).to_radians().sin_cos();
            let speed = f64::from(w.speed);
            let (x, y) = site.axes(-speed * c, -speed * s);
            Sample {
                time_usec: 0,
                wind: [x, y],
            }
        }
        _ => return None,
    };
    s.wind.iter().all(|v| v.is_finite()).then_some(s)
}

/// At most this many samples wait (a day at 10 Hz): a source stamping another clock cannot
/// grow the queue without bound.
pub const MAX_PENDING: usize = 1 << 20;

/// Samples in time order; the force at a time is that of the newest sample not after it.
#[derive(Debug)]
pub struct GustHold {
    weather: Weather,
    pending: VecDeque<Sample>,
    current: [f64; 2],
}

impl GustHold {
    pub fn new(weather: &Weather) -> GustHold {
        GustHold {
            weather: weather.clone(),
            pending: VecDeque::new(),
            current: [0.0; 2],
        }
    }

    /// A new drag law (from a ground station), keeping the samples.
    pub fn set_law(&mut self, w: &Weather) {
        self.weather.mode = w.mode;
        self.weather.air_density = w.air_density;
        self.weather.drag_coefficient = w.drag_coefficient;
        self.weather.reference_area = w.reference_area;
        self.weather.sway_area = w.sway_area;
    }

    /// Queues a sample (kept in time order; samples with the same time apply in arrival
    /// order). Refused (false) when [`MAX_PENDING`] samples wait already.
    pub fn push(&mut self, s: Sample) -> bool {
        if self.pending.len() >= MAX_PENDING {
            return false;
        }
        let at = self.pending.partition_point(|p| p.time_usec <= s.time_usec);
        self.pending.insert(at, s);
        true
    }

    /// The gust force from `time_usec` on, (along, across) the airship's axis, N.
    pub fn force_at(&mut self, time_usec: u64) -> [f64; 2] {
        while let Some(s) = self.pending.front() {
            if s.time_usec > time_usec {
                break;
            }
            self.current = s.wind;
            self.pending.pop_front();
        }
        match self.weather.mode {
            WindMode::Drag => drag_forces(&self.weather, self.current),
            WindMode::Force => self.current,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{WIND_COV_DATA, WIND_DATA};

    #[test]
    fn drag_law_gives_the_force_of_the_formula() {
        let w = Weather::default();
        // ½ · 1.225 kg/m³ · 0.3 · 60 m² · (4 m/s)² = 176.4 N, against the wind's direction sign.
        assert!((drag_force(&w, 4.0) - 176.4).abs() < 1e-12);
        assert!((drag_force(&w, -4.0) + 176.4).abs() < 1e-12);
        assert_eq!(drag_force(&w, 0.0), 0.0);
        let w2 = Weather {
            air_density: 1.0,
            drag_coefficient: 1.0,
            reference_area: 2.0,
            ..w.clone()
        };
        assert_eq!(drag_force(&w2, 3.0), 9.0);
        // The inverse against hand numbers too (the stand-in gust source sends these speeds; a
        // factor both directions shared would survive the round trip alone):
        // √(2 · 176.4 / (1.225 · 0.3 · 60)) = 4 m/s; √(2 · 9 / (1 · 1 · 2)) = 3 m/s.
        assert!((wind_for_force(&w, 176.4) - 4.0).abs() < 1e-12);
        assert!((wind_for_force(&w, -176.4) + 4.0).abs() < 1e-12);
        assert_eq!(wind_for_force(&w2, 9.0), 3.0);
        for f in [-274.0, -1.0, 0.0, 0.5, 200.0] {
            assert!((drag_force(&w, wind_for_force(&w, f)) - f).abs() < 1e-12);
        }
    }

    /// The 2-D law against hand numbers: the quadratic drag acts on the horizontal speed, each
    /// component on its own area; along the axis alone it is the 1-D law bit for bit; the
    /// inverse gives back the wind.
    #[test]
    fn the_drag_of_an_oblique_wind_uses_the_speed_and_each_axis_area() {
        let w = Weather {
            air_density: 1.0,
            drag_coefficient: 0.5,
            reference_area: 4.0,
            sway_area: 12.0,
            ..Weather::default()
        };
        // |v| = 5: ½ · 1 · 0.5 · 4 · 5 · 3 = 15 N; ½ · 1 · 0.5 · 12 · 5 · (−4) = −60 N.
        assert_eq!(drag_forces(&w, [3.0, -4.0]), [15.0, -60.0]);
        let d = Weather::default();
        for v in [-4.0, 0.0, 2.5] {
            assert_eq!(drag_forces(&d, [v, 0.0]), [drag_force(&d, v), 0.0]);
        }
        let wind = wind_for_forces(&w, [15.0, -60.0]);
        assert!(
            (wind[0] - 3.0).abs() < 1e-12 && (wind[1] + 4.0).abs() < 1e-12,
            "{wind:?}"
        );
        assert_eq!(
            wind_for_forces(&d, [200.0, 0.0]),
            [wind_for_force(&d, 200.0), 0.0]
        );
    }

    #[test]
    fn wind_messages_project_onto_the_airship_axis() {
        let site = Site {
            heading: 90.0,
            ..Site::default()
        };
        // Heading east: an east wind of 3 m/s is +3 along the axis, a north wind nothing.
        let cov = MavMessage::WIND_COV(WIND_COV_DATA {
            time_usec: 7,
            wind_x: 1.0,
            wind_y: 3.0,
            ..Default::default()
        });
        let s = sample(&site, &cov).unwrap();
        assert_eq!(s.time_usec, 7);
        assert!((s.wind[0] - 3.0).abs() < 1e-12);
        // The north wind is across the axis: heading east, north is to port, +Y.
        assert!((s.wind[1] - 1.0).abs() < 1e-12);
        // WIND from the west (270°) at 2 m/s blows east: +2 along the axis.
        let wind = MavMessage::WIND(WIND_DATA {
            direction: 270.0,
            speed: 2.0,
            speed_z: 0.0,
        });
        assert!((sample(&site, &wind).unwrap().wind[0] - 2.0).abs() < 1e-6);
        // Heading north: WIND from 60° at 2 m/s blows towards 240°, whose north component is
        // 2·cos 240° = −1 m/s (the east one, −√3, is across the axis).
        let north = Site {
            heading: 0.0,
            ..Site::default()
        };
        let from_60 = MavMessage::WIND(WIND_DATA {
            direction: 60.0,
            speed: 2.0,
            speed_z: 0.0,
        });
        let w = sample(&north, &from_60).unwrap().wind;
        assert!((w[0] + 1.0).abs() < 1e-6);
        // Heading north, port is west: the east component −√3 is +√3 across the axis.
        assert!((w[1] - 3f64.sqrt()).abs() < 1e-6);
        let nan = MavMessage::WIND_COV(WIND_COV_DATA {
            wind_x: f32::NAN,
            ..Default::default()
        });
        assert_eq!(sample(&site, &nan), None);
    }

    /// The queue's cap: MAX_PENDING samples wait, the next is refused (and the caller warns),
    /// and once the held time has consumed some, samples are taken again.
    #[test]
    fn at_most_max_pending_samples_wait() {
        let mut hold = GustHold::new(&Weather {
            mode: WindMode::Force,
            ..Weather::default()
        });
        let sample = |k: usize| Sample {
            time_usec: k as u64,
            wind: [k as f64, 0.0],
        };
        for k in 0..MAX_PENDING {
            assert!(hold.push(sample(k)), "sample {k} refused");
        }
        assert!(!hold.push(sample(MAX_PENDING)));
        assert!(!hold.push(sample(0)), "full means full, whatever the time");
        assert_eq!(hold.force_at(9), [9.0, 0.0]); // ten samples consumed
        for k in 0..10 {
            assert!(hold.push(sample(MAX_PENDING + k)));
        }
        assert!(!hold.push(sample(2 * MAX_PENDING)));
        assert_eq!(hold.force_at(u64::MAX), [(MAX_PENDING + 9) as f64, 0.0]);
    }

    #[test]
    fn samples_hold_from_their_time_on_whatever_order_they_arrive_in() {
        let w = Weather {
            mode: WindMode::Force,
            ..Weather::default()
        };
        let mut hold = GustHold::new(&w);
        for (t, f) in [(30, 3.0), (10, 1.0), (20, 2.0)] {
            hold.push(Sample {
                time_usec: t,
                wind: [f, -f],
            });
        }
        let got: Vec<f64> = [5, 10, 15, 20, 29, 30, 99]
            .iter()
            .map(|&t| {
                let f = hold.force_at(t);
                assert_eq!(f[1], -f[0]);
                f[0]
            })
            .collect();
        assert_eq!(got, [0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0]);
    }

    #[test]
    fn samples_of_the_same_time_apply_in_arrival_order() {
        let w = Weather {
            mode: WindMode::Force,
            ..Weather::default()
        };
        let mut hold = GustHold::new(&w);
        for f in [1.0, 2.0] {
            hold.push(Sample {
                time_usec: 10,
                wind: [f, 0.0],
            });
        }
        assert_eq!(hold.force_at(10), [2.0, 0.0]);
    }

    #[test]
    fn a_new_law_applies_to_the_samples_already_held() {
        let mut hold = GustHold::new(&Weather {
            mode: WindMode::Force,
            ..Weather::default()
        });
        hold.push(Sample {
            time_usec: 0,
            wind: [3.0, 4.0],
        });
        // |v| = 5 m/s: ½ · 1 · 1 · 2 m² · 5 · 3 = 15 N along, ½ · 1 · 1 · 6 m² · 5 · 4 = 60 N
        // across.
        hold.set_law(&Weather {
            mode: WindMode::Drag,
            air_density: 1.0,
            drag_coefficient: 1.0,
            reference_area: 2.0,
            sway_area: 6.0,
            ..Weather::default()
        });
        assert_eq!(hold.force_at(0), [15.0, 60.0]);
    }
}
