//! Which sensor messages go out at a step: HIL_GPS, HIL_STATE_QUATERNION and ODOMETRY at their
//! rates on simulated time (SET_MESSAGE_INTERVAL changes them), then HIL_SENSOR every step.
//! HIL_SENSOR goes last: it is what PX4 (and the stand-in) answer, and the ground truth of the
//! same instant must be there before the answer is computed.
//!
//! With `sensors.noise` the stream owns the sensor noise ([`Noise`], from `sensors.seed`): one
//! stream per autopilot connection, so its biases go on smoothly from step to step, and a seed
//! and configuration give the same messages bit for bit. HIL_SENSOR samples the IMU noise every
//! step; HIL_GPS advances the GPS error by the interval since the previous HIL_GPS.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HIL_GPS_DATA,
    HIL_STATE_QUATERNION_DATA, ODOMETRY_DATA,
};
use mavlink::MessageData;

use crate::config::{Sensors, Site};
use crate::noise::Noise;
use crate::sensors::{
    hil_gps, hil_sensor, hil_state, noisy_hil_gps, noisy_hil_sensor, odometry, AxisState,
};

use crate::wire::frames::Outbox;
use crate::wire::Stats;

use super::LinkStep;

/// A message sent every `interval` µs of simulated time.
#[derive(Clone, Copy, Debug)]
struct Rate {
    interval: Option<u64>,
    default: Option<u64>,
    next: u64,
}

impl Rate {
    fn hz(rate: f64) -> Rate {
        let interval = (rate > 0.0).then(|| (1e6 / rate).round().max(1.0) as u64);
        Rate {
            interval,
            default: interval,
            next: 0,
        }
    }

    fn due(&mut self, t_us: u64) -> bool {
        match self.interval {
            Some(i) if t_us >= self.next => {
                // On the grid k · interval; after a gap (a new interval), from now on.
                self.next += i;
                if self.next <= t_us {
                    self.next = t_us + i;
                }
                true
            }
            _ => false,
        }
    }
}

pub struct SensorStream {
    site: Site,
    sensors: Sensors,
    gps: Rate,
    state: Rate,
    odometry: Rate,
    /// The sensor noise; `None` with `sensors.noise = false` (the exact messages).
    noise: Option<Noise>,
    /// `t_us` of the last HIL_GPS.
    last_gps: Option<u64>,
}

impl SensorStream {
    /// The stream of HIL_SENSOR every `step` s (its noise's sample interval).
    pub fn new(site: &Site, sensors: &Sensors, step: f64) -> SensorStream {
        SensorStream {
            site: site.clone(),
            sensors: sensors.clone(),
            gps: Rate::hz(sensors.gps_rate),
            state: Rate::hz(sensors.state_rate),
            odometry: Rate::hz(sensors.odometry_rate),
            noise: sensors.noise.then(|| Noise::new(sensors, step)),
            last_gps: None,
        }
    }

    /// Queues the messages due at `t_us` (µs of the link's clock) for state `s`.
    pub fn push(
        &mut self,
        s: &AxisState,
        t_us: u64,
        time_usec: u64,
        out: &mut Outbox,
        stats: &mut Stats,
    ) {
        self.each(s, t_us, time_usec, |m| out.push(m, stats));
    }

    /// Queues the messages due at a step of the link (µs since the link started).
    pub fn push_step(&mut self, step: &LinkStep, out: &mut Outbox, stats: &mut Stats) {
        self.push(step.state, step.time_us, step.time_usec, out, stats);
    }

    /// The messages due at `t_us`, in sending order.
    fn each(
        &mut self,
        s: &AxisState,
        t_us: u64,
        time_usec: u64,
        mut send: impl FnMut(&MavMessage),
    ) {
        if self.gps.due(t_us) {
            let m = match &mut self.noise {
                Some(noise) => {
                    // The actual interval since the previous fix (none before the first).
                    let dt = match self.last_gps {
                        Some(last) if t_us > last => (t_us - last) as f64 * 1e-6,
                        _ => 0.0,
                    };
                    let e = noise.gps(dt);
                    noisy_hil_gps(&self.site, &self.sensors, s, time_usec, &e)
                }
                None => hil_gps(&self.site, &self.sensors, s, time_usec),
            };
            self.last_gps = Some(t_us);
            send(&MavMessage::HIL_GPS(m));
        }
        if self.state.due(t_us) {
            send(&MavMessage::HIL_STATE_QUATERNION(hil_state(
                &self.site, s, time_usec,
            )));
        }
        if self.odometry.due(t_us) {
            send(&MavMessage::ODOMETRY(odometry(&self.site, s, time_usec)));
        }
        let m = match &mut self.noise {
            Some(noise) => noisy_hil_sensor(&self.site, s, time_usec, &noise.imu()),
            None => hil_sensor(&self.site, s, time_usec),
        };
        send(&MavMessage::HIL_SENSOR(m));
    }

    /// The answer to a command on the simulator link: SET_MESSAGE_INTERVAL for the streamed
    /// messages (param2: µs, 0 the default rate, −1 off) is accepted, anything else unsupported.
    pub fn command(&mut self, c: &COMMAND_LONG_DATA) -> COMMAND_ACK_DATA {
        let result = if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
            let rate = match c.param1 as u32 {
                HIL_STATE_QUATERNION_DATA::ID => Some(&mut self.state),
                HIL_GPS_DATA::ID => Some(&mut self.gps),
                ODOMETRY_DATA::ID => Some(&mut self.odometry),
                _ => None,
            };
            match (rate, c.param2) {
                (Some(r), -1.0) => {
                    r.interval = None;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(r), 0.0) => {
                    r.interval = r.default;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(r), p) if p.is_finite() && p >= 1.0 => {
                    r.interval = Some(p.round() as u64);
                    r.next = 0;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(_), _) => MavResult::MAV_RESULT_DENIED,
                (None, _) => MavResult::MAV_RESULT_UNSUPPORTED,
            }
        } else {
            MavResult::MAV_RESULT_UNSUPPORTED
        };
        log::info!(
            "autopilot command {:?} ({}, {}): {:?}",
            c.command,
            c.param1,
            c.param2,
            result
        );
        COMMAND_ACK_DATA {
            command: c.command,
            result,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_run_on_simulated_time() {
        let mut r = Rate::hz(50.0);
        let sent: Vec<u64> = (0..26).map(|k| k * 4000).filter(|&t| r.due(t)).collect();
        assert_eq!(sent, [0, 20000, 40000, 60000, 80000, 100000]);
        let mut off = Rate::hz(0.0);
        assert!(!off.due(0));
    }

    #[test]
    fn set_message_interval_changes_the_rate_and_is_acknowledged() {
        let mut s = SensorStream::new(&Site::default(), &Sensors::default(), 0.004);
        let mut c = COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 115.0,
            param2: 4000.0,
            ..Default::default()
        };
        assert_eq!(s.command(&c).result, MavResult::MAV_RESULT_ACCEPTED);
        let sent = (0..5).filter(|k| s.state.due(k * 4000)).count();
        assert_eq!(sent, 5);
        c.param2 = -1.0;
        s.command(&c);
        assert!(!s.state.due(100_000));
        c.param1 = 30.0; // ATTITUDE: not a simulator stream
        assert_eq!(s.command(&c).result, MavResult::MAV_RESULT_UNSUPPORTED);
    }
    use crate::noise::GpsError;
    use crate::wire::framer::decode_datagram;
    use mavlink::dialects::ardupilotmega::HIL_SENSOR_DATA;
    use rand_distr::{Distribution, StandardNormal};

    const STEP: f64 = 0.004;
    const STEP_US: u64 = 4000;

    /// The messages of `steps` steps at state `s`, as the bridge sends them.
    fn run(sensors: &Sensors, s: &AxisState, steps: u64) -> Vec<MavMessage> {
        let mut stream = SensorStream::new(&Site::default(), sensors, STEP);
        let mut all = Vec::new();
        for k in 0..steps {
            stream.each(s, k * STEP_US, 1_000_000 + k * STEP_US, |m| {
                all.push(m.clone())
            });
        }
        all
    }

    fn imu(all: &[MavMessage]) -> Vec<HIL_SENSOR_DATA> {
        let pick = |m: &MavMessage| match m {
            MavMessage::HIL_SENSOR(d) => Some(d.clone()),
            _ => None,
        };
        all.iter().filter_map(pick).collect()
    }

    fn gps(all: &[MavMessage]) -> Vec<HIL_GPS_DATA> {
        let pick = |m: &MavMessage| match m {
            MavMessage::HIL_GPS(d) => Some(d.clone()),
            _ => None,
        };
        all.iter().filter_map(pick).collect()
    }

    /// The bytes on the wire of `steps` steps.
    fn wire(sensors: &Sensors, s: &AxisState, steps: u64) -> Vec<u8> {
        let mut stream = SensorStream::new(&Site::default(), sensors, STEP);
        let (mut out, mut stats) = (Outbox::new(1, 51), Stats::default());
        for k in 0..steps {
            stream.push(
                s,
                k * STEP_US,
                1_000_000 + k * STEP_US,
                &mut out,
                &mut stats,
            );
        }
        out.take()
    }

    const MOVING: AxisState = AxisState {
        x: 3.21,
        v: -0.47,
        a: 0.1,
        y: 0.0,
        vy: 0.0,
        ay: 0.0,
        g: 9.81,
    };

    /// At rest under the FMU's default gravity.
    fn resting() -> AxisState {
        AxisState::at_rest(9.81)
    }

    #[test]
    fn without_noise_the_stream_is_bit_identical_to_the_exact_messages() {
        let sensors = Sensors {
            noise: false,
            odometry_rate: 50.0,
            ..Sensors::default()
        };
        let site = Site::default();
        let bytes = wire(&sensors, &MOVING, 1000);
        // The same schedule by hand, from the exact functions.
        let (mut out, mut stats) = (Outbox::new(1, 51), Stats::default());
        for k in 0..1000u64 {
            let (t_us, time_usec) = (k * STEP_US, 1_000_000 + k * STEP_US);
            if t_us % 100_000 == 0 {
                let m = hil_gps(&site, &sensors, &MOVING, time_usec);
                out.push(&MavMessage::HIL_GPS(m), &mut stats);
            }
            if t_us % 20_000 == 0 {
                let m = hil_state(&site, &MOVING, time_usec);
                out.push(&MavMessage::HIL_STATE_QUATERNION(m), &mut stats);
                let m = odometry(&site, &MOVING, time_usec);
                out.push(&MavMessage::ODOMETRY(m), &mut stats);
            }
            let m = hil_sensor(&site, &MOVING, time_usec);
            out.push(&MavMessage::HIL_SENSOR(m), &mut stats);
        }
        assert_eq!(bytes, out.take());
        // With noise the same schedule, other bytes.
        let noisy = wire(
            &Sensors {
                noise: true,
                ..sensors
            },
            &MOVING,
            1000,
        );
        assert_eq!(noisy.len(), bytes.len());
        assert_ne!(noisy, bytes);
    }

    #[test]
    fn a_seed_repeats_the_stream_bit_for_bit_and_another_seed_changes_it() {
        let a = wire(&Sensors::default(), &MOVING, 2000);
        assert_eq!(a, wire(&Sensors::default(), &MOVING, 2000));
        let other = Sensors {
            seed: 2,
            ..Sensors::default()
        };
        assert_ne!(a, wire(&other, &MOVING, 2000));
        // Ground truth stays exact: HIL_STATE_QUATERNION is the same under both seeds.
        let truth = |bytes: &[u8]| -> Vec<MavMessage> {
            let frames = decode_datagram(bytes, &mut Stats::default());
            let pick = |(_, m): (_, MavMessage)| {
                matches!(m, MavMessage::HIL_STATE_QUATERNION(_)).then_some(m)
            };
            frames.into_iter().filter_map(pick).collect()
        };
        let (ta, tb) = (truth(&a), truth(&wire(&other, &MOVING, 2000)));
        assert_eq!(ta.len(), 2000 / 5);
        assert_eq!(ta, tb);
    }

    /// PX4's DataValidator::put (`src/lib/data_validator/DataValidator.cpp`),
    /// its stale-data rule written out: for each sample, dimension by dimension in order, when
    /// |value[i] − previous value[i]| < 1e-6 one counter (per sensor) goes up by one, otherwise
    /// it goes back to 0; above 100 (VALUE_EQUAL_COUNT_DEFAULT) the sensor is STALE.
    struct DataValidator {
        previous: Option<Vec<f32>>,
        equal_count: u32,
        max_count: u32,
    }

    impl DataValidator {
        fn new() -> DataValidator {
            DataValidator {
                previous: None,
                equal_count: 0,
                max_count: 0,
            }
        }

        fn put(&mut self, value: &[f32]) {
            if let Some(prev) = &self.previous {
                for (p, v) in prev.iter().zip(value) {
                    if (p - v).abs() < 0.000_001 {
                        self.equal_count += 1;
                    } else {
                        self.equal_count = 0;
                    }
                    self.max_count = self.max_count.max(self.equal_count);
                }
            }
            self.previous = Some(value.to_vec());
        }
    }

    #[test]
    fn at_rest_no_sensor_repeats_itself_as_px4s_data_validator_sees_it() {
        let samples = imu(&run(&Sensors::default(), &resting(), 10_000));
        assert_eq!(samples.len(), 10_000);
        type Values = fn(&HIL_SENSOR_DATA) -> Vec<f32>;
        let groups: [(&str, Values); 4] = [
            ("accel", |m| vec![m.xacc, m.yacc, m.zacc]),
            ("gyro", |m| vec![m.xgyro, m.ygyro, m.zgyro]),
            ("mag", |m| vec![m.xmag, m.ymag, m.zmag]),
            ("baro", |m| vec![m.abs_pressure]),
        ];
        for (name, values) in groups {
            let mut v = DataValidator::new();
            let mut repeats = vec![0u32; values(&samples[0]).len()];
            for w in samples.windows(2) {
                v.put(&values(&w[0]));
                let (a, b) = (values(&w[0]), values(&w[1]));
                for (r, (x, y)) in repeats.iter_mut().zip(a.iter().zip(&b)) {
                    *r += u32::from((x - y).abs() < 1e-6);
                }
            }
            v.put(&values(&samples[samples.len() - 1]));
            eprintln!(
                "{name}: counter at most {}, repeats per axis {repeats:?}",
                v.max_count
            );
            // The exact stream: every comparison equal, the counter up by 3 per sample (1 for
            // the barometer), stale after 34 (100) samples. With noise a pair is within 1e-6
            // with probability ≈ w·pdf(0) of the consecutive difference (σ_d = √2·σ_white),
            // w the width of the "equal" window: 2e-6 where f32 is finer than that (gyro:
            // 2e-6/(√(2π)·5.4e-3) = 1.5e-4 per step; mag 9e-5; accel 2e-5, zacc 3e-5 with its
            // 9.5e-7 f32 step at 9.81), one f32 step for abs_pressure (6.1e-5 hPa at 955 hPa:
            // 6.1e-5/(√(2π)·0.038) = 6.4e-4 per step, the worst). The counter reaches 3 only
            // through three such repeats in a row: ≈ 1e4·(6.4e-4)³ = 3e-6 over the run. So
            // ≤ 2, far below PX4's 100.
            assert!(
                v.max_count <= 2,
                "{name}: DataValidator count reached {} (repeats per axis {repeats:?})",
                v.max_count
            );
            // No channel repeats in more than 0.2 % of its pairs (expected at most 6.4 ± 2.5
            // of 10,000: abs_pressure; gyro 1.5, mag 0.9, accel 0.3 per axis).
            assert!(
                repeats.iter().all(|&r| r <= 20),
                "{name}: repeats per axis {repeats:?}"
            );
        }
        // The derived altitude follows the noisy pressure (ISA inverse), not the exact altitude.
        let alt: Vec<f32> = samples.iter().map(|m| m.pressure_alt).collect();
        assert!(alt.windows(2).all(|w| w[0] != w[1]));
    }

    /// EKF2's preflight GPS checks at rest (PX4 `ekf2`, `gps_checks.cpp`), re-implemented: per
    /// fix, dt = time since the previous fix clamped to 1 ms…10 s (the first fix: 10 s), and the
    /// low-pass coefficient α = dt / 10 s. The position derivative (Δnorth, Δeast, Δdown)/dt
    /// (zero at the first fix), each axis clamped to ±10× its limit, the horizontal velocity
    /// clamped to ±10× 0.1 m/s and the vertical one to ±10× 0.2 m/s, are each low-passed
    /// f ← α·x + (1 − α)·f. Fails: hdrift |f_pos(N, E)| > 0.1 m/s (EKF2_REQ_HDRIFT), vdrift
    /// |f_pos(D)| > 0.2 m/s (EKF2_REQ_VDRIFT), hspeed |f_vel(N, E)| > 0.1 m/s, vspeed
    /// |f_vel(D)| > 0.2 m/s.
    #[derive(Default)]
    struct DriftCheck {
        previous: Option<(u64, [f64; 3])>,
        position: [f64; 3],
        velocity: [f64; 3],
    }

    const LIMITS: [f64; 4] = [0.1, 0.2, 0.1, 0.2];

    impl DriftCheck {
        /// The four metrics after fix `m`: hdrift, vdrift, hspeed, vspeed (m/s).
        fn put(&mut self, site: &Site, m: &HIL_GPS_DATA) -> [f64; 4] {
            let (n, e) = site.local(f64::from(m.lat) * 1e-7, f64::from(m.lon) * 1e-7);
            let p = [n, e, -f64::from(m.alt) * 1e-3];
            let limit = [0.1, 0.1, 0.2];
            let dt = match self.previous {
                Some((t, _)) => ((m.time_usec - t) as f64 * 1e-6).clamp(1e-3, 10.0),
                None => 10.0,
            };
            let alpha = dt / 10.0;
            let v = [m.vn, m.ve, m.vd].map(|c| f64::from(c) * 0.01);
            for i in 0..3 {
                let d = self.previous.map_or(0.0, |(_, q)| (p[i] - q[i]) / dt);
                let d = d.clamp(-10.0 * limit[i], 10.0 * limit[i]);
                self.position[i] = alpha * d + (1.0 - alpha) * self.position[i];
                let v = v[i].clamp(-10.0 * limit[i], 10.0 * limit[i]);
                self.velocity[i] = alpha * v + (1.0 - alpha) * self.velocity[i];
            }
            self.previous = Some((m.time_usec, p));
            [
                self.position[0].hypot(self.position[1]),
                self.position[2].abs(),
                self.velocity[0].hypot(self.velocity[1]),
                self.velocity[2].abs(),
            ]
        }
    }

    /// The worst of each metric over the fixes from 10 s on. EKF2 uses GPS after the checks
    /// have passed for 10 s; before that the filters still hold the first fix at full weight
    /// (α = 1: its velocity error alone, σ 0.05 m/s per axis).
    fn worst_after_10_s(fixes: &[HIL_GPS_DATA]) -> [f64; 4] {
        let mut check = DriftCheck::default();
        let mut worst = [0.0f64; 4];
        for (k, m) in fixes.iter().enumerate() {
            let now = check.put(&Site::default(), m);
            if k >= 100 {
                for (w, x) in worst.iter_mut().zip(now) {
                    *w = w.max(x);
                }
            }
        }
        worst
    }

    #[test]
    fn at_rest_the_gps_passes_ekf2s_drift_checks() {
        // 60 s of 10 Hz fixes: 600.
        let fixes = gps(&run(&Sensors::default(), &resting(), 15_000));
        assert_eq!(fixes.len(), 600);
        let worst = worst_after_10_s(&fixes);
        // Expected (noise.rs): a 60 s Gauss–Markov error of σ 0.3 m moves ≈ 1.7 cm per fix,
        // independent increments, so the filtered derivative has σ ≈ 0.17·√(α/(2−α)) =
        // 0.012 m/s per axis (0.016 m/s down, σ 0.4 m), the white 0.05 m/s velocity error
        // 0.0035 m/s: their worst over 50 s stays well below the limits.
        eprintln!(
            "EKF2 checks at rest, worst from 10 s to 60 s: {worst:.4?} m/s, limits {LIMITS:?}"
        );
        for (w, limit) in worst.iter().zip(LIMITS) {
            assert!(*w < limit, "{worst:?}");
        }
        // The fixes do move: lat/lon repeat only where the 1.7 cm step is inside the 1e-7°
        // grid on both axes (1.1 cm north, 0.75 cm east): ≈ 0.26·0.17 ≈ 4 % of the fixes.
        let still = fixes
            .windows(2)
            .filter(|w| (w[0].lat, w[0].lon) == (w[1].lat, w[1].lon))
            .count();
        assert!(still < 60, "{still} of 599 fixes did not move");
    }

    #[test]
    fn white_gps_position_noise_of_the_same_sigma_runs_at_the_drift_limit() {
        // Why the position error is Gauss–Markov: white N(0, 0.3²) per fix at 10 Hz differs by
        // ≈ 4 m/s per fix, clamped to ±1 m/s, and that filters to ≈ 0.05 m/s per axis: its
        // worst over 60 s reaches the 0.1 m/s limit. 20 seeds of 60 s each, white and ours.
        let (site, sensors) = (Site::default(), Sensors::default());
        let (mut white_fails, mut ours_worst) = (0, 0.0f64);
        for seed in 0..20 {
            let mut rng = crate::noise::rng(seed, crate::noise::Stream::GpsPosition);
            let mut w = || -> f64 { 0.3 * Distribution::<f64>::sample(&StandardNormal, &mut rng) };
            let fixes: Vec<HIL_GPS_DATA> = (0..600u64)
                .map(|k| {
                    let e = GpsError {
                        position: [w(), w(), 0.0],
                        velocity: [0.0; 3],
                    };
                    let t = 1_000_000 + k * 100_000;
                    noisy_hil_gps(&site, &sensors, &resting(), t, &e)
                })
                .collect();
            white_fails += usize::from(worst_after_10_s(&fixes)[0] > 0.1);
            let ours = Sensors {
                seed,
                ..sensors.clone()
            };
            let fixes = gps(&run(&ours, &resting(), 15_000));
            ours_worst = ours_worst.max(worst_after_10_s(&fixes)[0]);
        }
        eprintln!(
            "hdrift: white fails in {white_fails} of 20 runs; ours at worst {ours_worst:.4} m/s"
        );
        // Measured: white fails in 7 of 20; the Gauss–Markov error stays below 0.04 m/s.
        assert!(white_fails >= 3, "{white_fails}");
        assert!(ours_worst < 0.06, "{ours_worst}");
    }
}
