//! The airship's state as the sensor messages of PX4's simulator protocol, and back: the model
//! moves the airship along its axis X (heading ψ from north) and, with motion = spatial, across
//! it along Y, at constant altitude, level. The model's frame is X forward, Z up, right-handed,
//! so Y points to port: north = x cos ψ + y sin ψ, east = x sin ψ − y cos ψ, and body FRD's
//! right is −Y (docs/bridge.md, Sensor messages).
//! The stand-in autopilot decodes with the inverse functions here, so both sides agree.
//! [`hil_sensor`] and [`hil_gps`] are the exact values; [`noisy_hil_sensor`] and
//! [`noisy_hil_gps`] add one sample of [`crate::noise`] to them (ground truth stays exact).

use mavlink::dialects::ardupilotmega::{
    HilSensorUpdatedFlags, MavEstimatorType, MavFrame, HIL_GPS_DATA, HIL_SENSOR_DATA,
    HIL_STATE_QUATERNION_DATA, ODOMETRY_DATA,
};

use crate::config::{Sensors, Site};
use crate::noise::{GpsError, ImuError};

/// WGS-84 equatorial radius: the local tangent plane ↔ latitude/longitude (equirectangular,
/// exact inverse of itself; over the model's few tens of metres it equals PX4's projection).
const EARTH_RADIUS: f64 = 6_378_137.0;

/// Standard gravity, m/s²: the unit of MAVLink's mG and of kilograms-force, not the model's g.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The airship's horizontal motion at one instant, and the gravity it is in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisState {
    /// x_A, m; ẋ_A, m/s; ẍ_A, m/s²: along the axis.
    pub x: f64,
    pub v: f64,
    pub a: f64,
    /// y_A, ẏ_A, ÿ_A: across it, towards port (0 in the planar model).
    pub y: f64,
    pub vy: f64,
    pub ay: f64,
    /// The FMU's gravity g, m/s² (its start value, or `fmu.parameters`): the accelerometer
    /// reads a − g, as the model moves under it.
    pub g: f64,
}

impl AxisState {
    /// At rest at the origin under gravity `g`.
    pub fn at_rest(g: f64) -> AxisState {
        AxisState {
            x: 0.0,
            v: 0.0,
            a: 0.0,
            y: 0.0,
            vy: 0.0,
            ay: 0.0,
            g,
        }
    }
}

/// ISA troposphere: pressure (hPa) and temperature (°C) at an altitude (m).
pub fn isa(altitude: f64) -> (f64, f64) {
    let t = 288.15 - 0.0065 * altitude;
    let p = 1013.25 * (t / 288.15).powf(5.255_88);
    (p, t - 273.15)
}

/// The altitude (m) of an ISA pressure (hPa): the inverse of [`isa`].
pub fn isa_altitude(pressure: f64) -> f64 {
    288.15 / 0.0065 * (1.0 - (pressure / 1013.25).powf(1.0 / 5.255_88))
}

impl Site {
    fn psi(&self) -> f64 {
        self.heading.to_radians()
    }

    /// North and east of home, m, of the point (x, y) of the model's frame (X along the
    /// heading, Y to port); a velocity alike.
    pub fn ned(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.psi().sin_cos();
        (x * c + y * s, x * s - y * c)
    }

    /// The model-frame components (x, y) of a north/east vector: the inverse of [`Site::ned`]
    /// (the map is a reflection composed with a rotation, its own inverse).
    pub fn axes(&self, north: f64, east: f64) -> (f64, f64) {
        self.ned(north, east)
    }

    /// The axis component of a north/east vector.
    pub fn along_axis(&self, north: f64, east: f64) -> f64 {
        self.axes(north, east).0
    }

    /// Latitude and longitude, degrees, of a point north/east of home.
    pub fn geodetic(&self, north: f64, east: f64) -> (f64, f64) {
        let lat = self.home_lat + (north / EARTH_RADIUS).to_degrees();
        let lon =
            self.home_lon + (east / (EARTH_RADIUS * self.home_lat.to_radians().cos())).to_degrees();
        (lat, lon)
    }

    /// North/east of home, m, of a latitude/longitude (inverse of [`Site::geodetic`]).
    pub fn local(&self, lat: f64, lon: f64) -> (f64, f64) {
        let north = (lat - self.home_lat).to_radians() * EARTH_RADIUS;
        let east =
            (lon - self.home_lon).to_radians() * EARTH_RADIUS * self.home_lat.to_radians().cos();
        (north, east)
    }

    /// Attitude quaternion (w, x, y, z), body FRD to NED: level, yawed by the heading.
    pub fn attitude(&self) -> [f32; 4] {
        let h = 0.5 * self.psi();
        [h.cos() as f32, 0.0, 0.0, h.sin() as f32]
    }

    /// Earth's field in the body frame, gauss: the NED field rotated by −ψ about down.
    pub fn mag_body(&self) -> [f64; 3] {
        let [n, e, d] = self.mag_field;
        let (s, c) = self.psi().sin_cos();
        [c * n + s * e, -s * n + c * e, d]
    }
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

fn cm_s(v: f64) -> i16 {
    (v * 100.0).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// HIL_GPS `vel`: ground speed, cm/s.
fn speed_cm_s(v: f64) -> u16 {
    (v * 100.0).round().min(65534.0) as u16
}

/// HIL_GPS `cog`: a course, cdeg in 0…35999.
fn course_cdeg(deg: f64) -> u16 {
    (deg.rem_euclid(360.0) * 100.0).round() as u16 % 36000
}

/// The accelerometer's specific force, body FRD, m/s²: level; right is −Y.
fn specific_force(s: &AxisState) -> [f64; 3] {
    [s.a, -s.ay, -s.g]
}

/// HIL_SENSOR, `id` 0: accelerometer (specific force, body FRD), gyro (zero: the planar
/// airship does not rotate), magnetometer, barometer; no differential pressure.
pub fn hil_sensor(site: &Site, s: &AxisState, time_usec: u64) -> HIL_SENSOR_DATA {
    let (pressure, temperature) = isa(site.altitude);
    let mag = site.mag_body();
    let acc = specific_force(s);
    // Accelerometer, gyro, magnetometer and barometer groups (0x1BFF): all but diff_pressure.
    let f = HilSensorUpdatedFlags::all()
        - HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_DIFF_PRESSURE
        - HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_RESET;
    HIL_SENSOR_DATA {
        time_usec,
        xacc: acc[0] as f32,
        yacc: acc[1] as f32,
        zacc: acc[2] as f32,
        xgyro: 0.0,
        ygyro: 0.0,
        zgyro: 0.0,
        xmag: mag[0] as f32,
        ymag: mag[1] as f32,
        zmag: mag[2] as f32,
        abs_pressure: pressure as f32,
        diff_pressure: 0.0,
        pressure_alt: site.altitude as f32,
        temperature: temperature as f32,
        fields_updated: f,
        id: 0,
    }
}

/// HIL_SENSOR with one sample of sensor error `e` on the accelerometer, gyro, magnetometer and
/// barometer; `pressure_alt` is the ISA altitude of the noisy pressure, so the two agree.
pub fn noisy_hil_sensor(
    site: &Site,
    s: &AxisState,
    time_usec: u64,
    e: &ImuError,
) -> HIL_SENSOR_DATA {
    let (pressure, _) = isa(site.altitude);
    let pressure = pressure + e.baro;
    let acc = specific_force(s);
    let mag = site.mag_body();
    let f32_of = |v: [f64; 3]| v.map(|x| x as f32);
    let [xacc, yacc, zacc] = f32_of(std::array::from_fn(|i| acc[i] + e.accel[i]));
    // The airship does not rotate: the gyro reads its error alone.
    let [xgyro, ygyro, zgyro] = f32_of(e.gyro);
    let [xmag, ymag, zmag] = f32_of(std::array::from_fn(|i| mag[i] + e.mag[i]));
    HIL_SENSOR_DATA {
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        xmag,
        ymag,
        zmag,
        abs_pressure: pressure as f32,
        pressure_alt: isa_altitude(pressure) as f32,
        ..hil_sensor(site, s, time_usec)
    }
}

/// HIL_GPS: a 3D fix at the airship's position, NED velocity and course over ground.
pub fn hil_gps(site: &Site, sensors: &Sensors, s: &AxisState, time_usec: u64) -> HIL_GPS_DATA {
    let (n, e) = site.ned(s.x, s.y);
    let (lat, lon) = site.geodetic(n, e);
    let (vn, ve) = site.ned(s.v, s.vy);
    // Course over ground: along the axis the heading when moving forward (or at rest), its
    // reverse backwards; with a sideways velocity the direction of the ground velocity.
    let course = if s.vy != 0.0 {
        ve.atan2(vn).to_degrees()
    } else if s.v < 0.0 {
        site.heading + 180.0
    } else {
        site.heading
    };
    HIL_GPS_DATA {
        time_usec,
        lat: deg_e7(lat),
        lon: deg_e7(lon),
        alt: (site.altitude * 1000.0).round() as i32,
        eph: sensors.gps_eph,
        epv: sensors.gps_epv,
        vel: speed_cm_s(s.v.hypot(s.vy)),
        vn: cm_s(vn),
        ve: cm_s(ve),
        vd: 0,
        cog: course_cdeg(course),
        fix_type: 3,
        satellites_visible: sensors.satellites,
        id: 0,
        yaw: 0,
    }
}

/// HIL_GPS with the error `e` of one fix: lat/lon of the noisy north/east, alt of the noisy
/// height, vn/ve/vd of the noisy velocity, and `vel` and `cog` of its horizontal part.
pub fn noisy_hil_gps(
    site: &Site,
    sensors: &Sensors,
    s: &AxisState,
    time_usec: u64,
    e: &GpsError,
) -> HIL_GPS_DATA {
    let (n, east) = site.ned(s.x, s.y);
    let (lat, lon) = site.geodetic(n + e.position[0], east + e.position[1]);
    let (vn, ve) = site.ned(s.v, s.vy);
    let (vn, ve, vd) = (vn + e.velocity[0], ve + e.velocity[1], e.velocity[2]);
    HIL_GPS_DATA {
        lat: deg_e7(lat),
        lon: deg_e7(lon),
        // Position error down: the height is the altitude minus it.
        alt: ((site.altitude - e.position[2]) * 1000.0).round() as i32,
        vel: speed_cm_s(vn.hypot(ve)),
        vn: cm_s(vn),
        ve: cm_s(ve),
        vd: cm_s(vd),
        cog: course_cdeg(ve.atan2(vn).to_degrees()),
        ..hil_gps(site, sensors, s, time_usec)
    }
}

/// HIL_STATE_QUATERNION (ground truth): position in 1e-7 degrees (≈ 1 cm), velocity in cm/s,
/// the specific force in mG (of standard gravity, as PX4 reads it).
pub fn hil_state(site: &Site, s: &AxisState, time_usec: u64) -> HIL_STATE_QUATERNION_DATA {
    let (n, e) = site.ned(s.x, s.y);
    let (lat, lon) = site.geodetic(n, e);
    let (vn, ve) = site.ned(s.v, s.vy);
    let mg = |a: f64| {
        (a / STANDARD_GRAVITY * 1000.0)
            .round()
            .clamp(-32768.0, 32767.0) as i16
    };
    HIL_STATE_QUATERNION_DATA {
        time_usec,
        attitude_quaternion: site.attitude(),
        lat: deg_e7(lat),
        lon: deg_e7(lon),
        alt: (site.altitude * 1000.0).round() as i32,
        vx: cm_s(vn),
        vy: cm_s(ve),
        vz: 0,
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: mg(s.a),
        yacc: mg(-s.ay),
        zacc: mg(-s.g),
        ..Default::default()
    }
}

/// ODOMETRY: float position in local NED (home at the origin), velocity in body FRD.
pub fn odometry(site: &Site, s: &AxisState, time_usec: u64) -> ODOMETRY_DATA {
    let (n, e) = site.ned(s.x, s.y);
    let mut unknown = [0.0f32; 21];
    unknown[0] = f32::NAN; // MAVLink: NaN in the first element = covariance unknown
    ODOMETRY_DATA {
        time_usec,
        x: n as f32,
        y: e as f32,
        z: 0.0,
        q: site.attitude(),
        vx: s.v as f32,
        vy: -s.vy as f32,
        vz: 0.0,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: 0.0,
        pose_covariance: unknown,
        velocity_covariance: unknown,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE,
        quality: 100,
    }
}

/// x_A and ẋ_A from ODOMETRY.
pub fn axis_from_odometry(site: &Site, o: &ODOMETRY_DATA) -> (f64, f64) {
    (
        site.along_axis(f64::from(o.x), f64::from(o.y)),
        f64::from(o.vx),
    )
}

/// (x_A, y_A) and (ẋ_A, ẏ_A) from ODOMETRY (its velocity is body FRD: right is −Y).
pub fn position_from_odometry(site: &Site, o: &ODOMETRY_DATA) -> ([f64; 2], [f64; 2]) {
    let (x, y) = site.axes(f64::from(o.x), f64::from(o.y));
    ([x, y], [f64::from(o.vx), -f64::from(o.vy)])
}

/// x_A and ẋ_A from HIL_STATE_QUATERNION (≈ 1 cm, 1 cm/s resolution).
pub fn axis_from_state(site: &Site, s: &HIL_STATE_QUATERNION_DATA) -> (f64, f64) {
    let ([x, _], [v, _]) = position_from_state(site, s);
    (x, v)
}

/// (x_A, y_A) and (ẋ_A, ẏ_A) from HIL_STATE_QUATERNION.
pub fn position_from_state(site: &Site, s: &HIL_STATE_QUATERNION_DATA) -> ([f64; 2], [f64; 2]) {
    let (n, e) = site.local(f64::from(s.lat) * 1e-7, f64::from(s.lon) * 1e-7);
    let (vx, vy) = site.axes(f64::from(s.vx) * 0.01, f64::from(s.vy) * 0.01);
    let (x, y) = site.axes(n, e);
    ([x, y], [vx, vy])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_matches_the_standard_atmosphere_table() {
        // ICAO standard atmosphere: 0 m 1013.25 hPa 15 °C; 500 m 954.61 hPa 11.75 °C; 1000 m 898.75 hPa.
        assert_eq!(isa(0.0), (1013.25, 15.0));
        let (p, t) = isa(500.0);
        assert!(
            (p - 954.61).abs() < 0.01 && (t - 11.75).abs() < 1e-9,
            "{p} {t}"
        );
        assert!((isa(1000.0).0 - 898.75).abs() < 0.01);
    }

    #[test]
    fn isa_altitude_inverts_isa() {
        for h in [-100.0, 0.0, 488.0, 3000.0] {
            assert!((isa_altitude(isa(h).0) - h).abs() < 1e-6, "{h}");
        }
    }

    #[test]
    fn moving_the_noisy_sensors_average_to_the_exact_values() {
        use crate::noise::Noise;
        // Moving (a, v, x ≠ 0) on a 30° heading, backwards: course 210°.
        let site = Site {
            heading: 30.0,
            ..Site::default()
        };
        let s = AxisState {
            x: 3.21,
            v: -1.5,
            a: 0.1,
            y: 0.0,
            vy: 0.0,
            ay: 0.0,
            g: 9.81,
        };
        let sensors = Sensors::default();
        let step = 0.004;
        // One HIL_SENSOR and one HIL_GPS from each of n seeds: independent samples, each with
        // its own turn-on bias, so the mean's standard error is σ/√n with σ² = σ_white² +
        // σ_bias² (+ q²/12 for a message's quantum q). Bound: 5 standard errors (a chance
        // failure 6e-7 per value), plus the f32 rounding of the exact value.
        let n = 4000;
        let mut sums = [0.0f64; 18];
        for seed in 0..n {
            let mut noise = Noise::new(
                &Sensors {
                    seed,
                    ..sensors.clone()
                },
                step,
            );
            let m = noisy_hil_sensor(&site, &s, 1, &noise.imu());
            let g = noisy_hil_gps(&site, &sensors, &s, 1, &noise.gps(0.0));
            let (north, east) = site.local(f64::from(g.lat) * 1e-7, f64::from(g.lon) * 1e-7);
            let values = [
                m.xacc,
                m.yacc,
                m.zacc,
                m.xgyro,
                m.ygyro,
                m.zgyro,
                m.xmag,
                m.ymag,
                m.zmag,
                m.abs_pressure,
                m.pressure_alt,
            ]
            .map(f64::from)
            .into_iter()
            .chain([
                north,
                east,
                f64::from(g.alt) * 1e-3,
                f64::from(g.vn) * 0.01,
                f64::from(g.ve) * 0.01,
                f64::from(g.vd) * 0.01,
                f64::from(g.vel) * 0.01,
            ]);
            for (sum, v) in sums.iter_mut().zip(values) {
                *sum += v;
            }
        }
        // cog separately (degrees): 7 values above are GPS, the course is checked below.
        let exact = hil_sensor(&site, &s, 1);
        let (p, _) = isa(site.altitude);
        let (north, east) = site.ned(s.x, s.y);
        let (vn, ve) = site.ned(s.v, s.vy);
        let white = |d: f64| crate::noise::white_sigma(d, step);
        let imu_sigma = |m: &crate::config::SensorNoise| white(m.density).hypot(m.bias);
        let (acc, gyro, mag, baro) = (
            imu_sigma(&sensors.accel),
            imu_sigma(&sensors.gyro),
            imu_sigma(&sensors.mag),
            imu_sigma(&sensors.baro),
        );
        // dh/dp of the ISA at 488 m: ≈ 8.4 m/hPa (the curvature's bias, ½·h''·σ², is 1e-5 m).
        let dh_dp = (isa_altitude(p - 0.01) - isa_altitude(p + 0.01)) / 0.02;
        let (eph, epv) = (
            f64::from(sensors.gps_eph) * 0.01,
            f64::from(sensors.gps_epv) * 0.01,
        );
        let sv = sensors.gps.velocity.hypot(0.01 / 12f64.sqrt());
        let quantum = |q: f64| q / 12f64.sqrt();
        // Ground speed: E|v + noise| = |v| + σ²/(2|v|) to second order (the noise across the
        // track adds to the speed in quadrature): 0.8 mm/s here.
        let speed = s.v.abs() + sensors.gps.velocity.powi(2) / (2.0 * s.v.abs());
        let want: [(&str, f64, f64); 18] = [
            ("xacc", f64::from(exact.xacc), acc),
            ("yacc", f64::from(exact.yacc), acc),
            ("zacc", f64::from(exact.zacc), acc),
            ("xgyro", 0.0, gyro),
            ("ygyro", 0.0, gyro),
            ("zgyro", 0.0, gyro),
            ("xmag", f64::from(exact.xmag), mag),
            ("ymag", f64::from(exact.ymag), mag),
            ("zmag", f64::from(exact.zmag), mag),
            ("abs_pressure", p, baro),
            ("pressure_alt", site.altitude, baro * dh_dp),
            ("north", north, eph.hypot(quantum(0.0112))),
            ("east", east, eph.hypot(quantum(0.0076))),
            ("alt", site.altitude, epv.hypot(quantum(0.001))),
            ("vn", vn, sv),
            ("ve", ve, sv),
            ("vd", 0.0, sv),
            ("vel", speed, sv),
        ];
        for ((name, exact, sigma), sum) in want.into_iter().zip(sums) {
            let mean = sum / n as f64;
            let bound = 5.0 * sigma / (n as f64).sqrt() + 1e-6 * exact.abs();
            assert!(
                (mean - exact).abs() < bound,
                "{name}: mean {mean}, exact {exact}, bound {bound}"
            );
        }
        // Course over ground from the noisy velocity: σ ≈ σ_v/|v| = 1.9° per fix, symmetric
        // about the true course (210°, far from the 0/360 wrap).
        let cog: f64 = (0..n)
            .map(|seed| {
                let mut noise = Noise::new(
                    &Sensors {
                        seed,
                        ..sensors.clone()
                    },
                    step,
                );
                let e = noise.gps(0.0);
                f64::from(noisy_hil_gps(&site, &sensors, &s, 1, &e).cog) * 0.01
            })
            .sum::<f64>()
            / n as f64;
        let sigma = (sensors.gps.velocity / s.v.abs()).to_degrees();
        assert!(
            (cog - 210.0).abs() < 5.0 * sigma / (n as f64).sqrt() + 0.01,
            "cog {cog}"
        );
    }

    #[test]
    fn at_rest_the_accelerometer_reads_minus_g_and_the_compass_the_heading() {
        for (heading, g) in [(0.0, 9.81), (90.0, 9.5), (225.0, 1.62)] {
            let site = Site {
                heading,
                ..Site::default()
            };
            let m = hil_sensor(&site, &AxisState::at_rest(g), 1);
            assert_eq!((m.xacc, m.yacc, m.zacc), (0.0, 0.0, -g as f32));
            // Ground truth in mG of standard gravity: −1000 mG is 9.80665 m/s² whatever g is.
            let truth = hil_state(&site, &AxisState::at_rest(g), 1);
            assert_eq!(truth.zacc, (-g / 9.80665 * 1000.0).round() as i16);
            assert_eq!(m.fields_updated.bits(), 0x1BFF);
            assert_eq!(m.id, 0);
            // The heading a compass computes from the horizontal field (declination removed).
            let [n, e, _] = site.mag_field;
            let declination = e.atan2(n).to_degrees();
            let measured = (-f64::from(m.ymag)).atan2(f64::from(m.xmag)).to_degrees() + declination;
            assert!(
                (measured.rem_euclid(360.0) - heading).abs() < 1e-4,
                "{measured}"
            );
        }
    }

    #[test]
    fn positions_survive_the_round_trip_through_each_message() {
        let site = Site {
            heading: 30.0,
            ..Site::default()
        };
        let s = AxisState {
            x: 3.21,
            v: -0.47,
            a: 0.1,
            y: 0.0,
            vy: 0.0,
            ay: 0.0,
            g: 9.81,
        };
        let (x, v) = axis_from_odometry(&site, &odometry(&site, &s, 1));
        assert!((x - s.x).abs() < 1e-6 && (v - s.v).abs() < 1e-7, "{x} {v}");
        let (x, v) = axis_from_state(&site, &hil_state(&site, &s, 1));
        // 1e-7 degrees of latitude is 1.1 cm; velocity in cm/s.
        assert!(
            (x - s.x).abs() < 0.012 && (v - s.v).abs() < 0.011,
            "{x} {v}"
        );
        let gps = hil_gps(&site, &Sensors::default(), &s, 1);
        assert_eq!((gps.fix_type, gps.cog), (3, 21000));
        assert_eq!(gps.vel, 47);
        let (n, e) = site.local(f64::from(gps.lat) * 1e-7, f64::from(gps.lon) * 1e-7);
        assert!((site.along_axis(n, e) - s.x).abs() < 0.012);
    }

    /// motion = spatial, written out by hand: heading 30°, the airship at (x, y) = (1, 2) m,
    /// moving at (0.5, −0.3) m/s, accelerating at (0.2, 0.1) m/s². The frame is X forward, Z up,
    /// right-handed: Y is port, so north = x cos 30° + y sin 30° = 1.8660 m, east = x sin 30° −
    /// y cos 30° = −1.2321 m; vn = 0.2830, ve = 0.5098 m/s (28, 51 cm/s), ground speed
    /// 0.5831 m/s, course atan2(ve, vn) = 60.96°; body right is −Y, so the accelerometer reads
    /// −0.1 m/s² on y (−10 mG) and ODOMETRY's body vy is +0.3 m/s. The inverses give (x, y) back.
    #[test]
    fn a_sideways_motion_is_written_out_by_hand() {
        let site = hand_site();
        let s = AxisState {
            x: 1.0,
            v: 0.5,
            a: 0.2,
            y: 2.0,
            vy: -0.3,
            ay: 0.1,
            g: 9.81,
        };
        let o = odometry(&site, &s, 1);
        assert!((f64::from(o.x) - 1.866_025_4).abs() < 1e-6, "{}", o.x);
        assert!((f64::from(o.y) + 1.232_050_8).abs() < 1e-6, "{}", o.y);
        assert_eq!((o.vx, o.vy), (0.5, 0.3));
        let gps = hil_gps(&site, &Sensors::default(), &s, 1);
        assert_eq!((gps.vn, gps.ve, gps.vel, gps.cog), (28, 51, 58, 6096));
        let imu = hil_sensor(&site, &s, 1);
        assert_eq!((imu.xacc, imu.yacc), (0.2, -0.1));
        let truth = hil_state(&site, &s, 1);
        assert_eq!((truth.vx, truth.vy, truth.yacc), (28, 51, -10));
        let (p, v) = position_from_odometry(&site, &o);
        assert!(
            (p[0] - 1.0).abs() < 1e-6 && (p[1] - 2.0).abs() < 1e-6,
            "{p:?}"
        );
        assert!(
            (v[0] - 0.5).abs() < 1e-7 && (v[1] + 0.3).abs() < 1e-7,
            "{v:?}"
        );
        let (p, v) = position_from_state(&site, &truth);
        // 1e-7 degrees ≈ 1.1 cm; 1 cm/s.
        assert!(
            (p[0] - 1.0).abs() < 0.012 && (p[1] - 2.0).abs() < 0.012,
            "{p:?}"
        );
        assert!(
            (v[0] - 0.5).abs() < 0.011 && (v[1] + 0.3).abs() < 0.011,
            "{v:?}"
        );
    }

    /// The site of the hand-computed checks below: home 47° N 8° E at 500 m, axis 30° east of
    /// north (cos 30° = 0.8660254, sin 30° = 0.5), a field of (0.2, 0.05, 0.4) G NED.
    fn hand_site() -> Site {
        Site {
            home_lat: 47.0,
            home_lon: 8.0,
            altitude: 500.0,
            heading: 30.0,
            mag_field: [0.2, 0.05, 0.4],
        }
    }

    /// x = 10 m, ẋ = 2 m/s, ẍ = 0.5 m/s² under g = 9.81: moving and accelerating.
    const MOVING: AxisState = AxisState {
        x: 10.0,
        v: 2.0,
        a: 0.5,
        y: 0.0,
        vy: 0.0,
        ay: 0.0,
        g: 9.81,
    };

    fn hand_sensors() -> Sensors {
        Sensors {
            gps_eph: 30,
            gps_epv: 50,
            satellites: 11,
            ..Sensors::default()
        }
    }

    fn close(got: f32, want: f64, tol: f64, what: &str) {
        assert!(
            (f64::from(got) - want).abs() <= tol,
            "{what}: {got}, want {want}"
        );
    }

    // Every value below is written out from the MAVLink message definitions (units, frames)
    // and the geometry, not computed with this module's functions or their inverses:
    // north = 10·cos 30° = 8.660254 m, east = 10·sin 30° = 5 m; latitude 47° + north/R in
    // degrees = 47.00007779638567°, longitude 8° + east/(R·cos 47°) = 8.00006585905016° (R =
    // 6 378 137 m); vn = 173.205 cm/s, ve = 100 cm/s.

    #[test]
    fn hil_sensor_while_accelerating_is_written_out_by_hand() {
        let m = hil_sensor(&hand_site(), &MOVING, 1234);
        assert_eq!(m.time_usec, 1234);
        // Specific force, body FRD (x forward along the axis, z down): +ẍ forward, −g down.
        assert_eq!((m.xacc, m.yacc, m.zacc), (0.5, 0.0, -9.81));
        assert_eq!((m.xgyro, m.ygyro, m.zgyro), (0.0, 0.0, 0.0));
        // The NED field seen from a body yawed 30°: x = 0.2·cos + 0.05·sin, y = −0.2·sin +
        // 0.05·cos, z = down.
        close(m.xmag, 0.198_205_08, 1e-7, "xmag");
        close(m.ymag, -0.056_698_73, 1e-7, "ymag");
        close(m.zmag, 0.4, 1e-7, "zmag");
        // ICAO standard atmosphere at 500 m: 954.61 hPa, 11.75 °C.
        close(m.abs_pressure, 954.61, 0.005, "abs_pressure");
        close(m.temperature, 11.75, 1e-5, "temperature");
        close(m.pressure_alt, 500.0, 0.0, "pressure_alt");
        assert_eq!(m.diff_pressure, 0.0);
    }

    #[test]
    fn noisy_hil_sensor_adds_each_error_to_its_own_field() {
        let e = ImuError {
            accel: [0.1, -0.2, 0.3],
            gyro: [0.01, -0.02, 0.03],
            mag: [0.001, -0.002, 0.003],
            // 954.61 − 55.86 = 898.75 hPa: the ICAO table's pressure at 1000 m.
            baro: -55.86,
        };
        let m = noisy_hil_sensor(&hand_site(), &MOVING, 77, &e);
        assert_eq!(m.time_usec, 77);
        close(m.xacc, 0.6, 1e-6, "xacc");
        close(m.yacc, -0.2, 1e-6, "yacc");
        close(m.zacc, -9.51, 1e-6, "zacc");
        close(m.xgyro, 0.01, 1e-9, "xgyro");
        close(m.ygyro, -0.02, 1e-9, "ygyro");
        close(m.zgyro, 0.03, 1e-9, "zgyro");
        close(m.xmag, 0.199_205_08, 1e-7, "xmag");
        close(m.ymag, -0.058_698_73, 1e-7, "ymag");
        close(m.zmag, 0.403, 1e-7, "zmag");
        close(m.abs_pressure, 898.75, 0.01, "abs_pressure");
        // The table's 0.01 hPa is 0.09 m at 8.7 m/hPa.
        close(m.pressure_alt, 1000.0, 0.2, "pressure_alt");
        assert_eq!(m.fields_updated.bits(), 0x1BFF);
    }

    #[test]
    fn hil_gps_while_moving_is_written_out_by_hand() {
        let site = hand_site();
        let g = hil_gps(&site, &hand_sensors(), &MOVING, 99);
        assert_eq!(g.time_usec, 99);
        assert_eq!((g.lat, g.lon, g.alt), (470_000_778, 80_000_659, 500_000));
        assert_eq!((g.eph, g.epv, g.satellites_visible), (30, 50, 11));
        assert_eq!((g.vel, g.vn, g.ve, g.vd), (200, 173, 100, 0));
        assert_eq!((g.cog, g.fix_type, g.id, g.yaw), (3000, 3, 0, 0));
        // Backwards the velocity turns round and the course with it: 210°.
        let back = AxisState { v: -2.0, ..MOVING };
        let g = hil_gps(&site, &hand_sensors(), &back, 99);
        assert_eq!((g.vel, g.vn, g.ve, g.cog), (200, -173, -100, 21_000));
        // At rest the course is the heading; on a 330° axis backwards it wraps to 150°.
        let rest = AxisState { v: 0.0, ..MOVING };
        assert_eq!(hil_gps(&site, &hand_sensors(), &rest, 1).cog, 3000);
        let north_west = Site {
            heading: 330.0,
            ..hand_site()
        };
        assert_eq!(hil_gps(&north_west, &hand_sensors(), &back, 1).cog, 15_000);
    }

    #[test]
    fn noisy_hil_gps_puts_the_error_in_position_height_and_velocity() {
        let e = GpsError {
            position: [1.0, -2.0, 0.5],
            velocity: [0.5, -0.6, 0.3],
        };
        let g = noisy_hil_gps(&hand_site(), &hand_sensors(), &MOVING, 5, &e);
        assert_eq!(g.time_usec, 5);
        // north 9.660254 m, east 3 m: 47.0000867795°, 8.0000395154°; height 500 − 0.5 m (the
        // error is down).
        assert_eq!((g.lat, g.lon, g.alt), (470_000_868, 80_000_395, 499_500));
        // vn 1.732 + 0.5, ve 1 − 0.6, vd 0.3 m/s; ground speed √(2.232² + 0.4²) = 2.2676 m/s;
        // course atan2(0.4, 2.232) = 10.16°.
        assert_eq!((g.vn, g.ve, g.vd), (223, 40, 30));
        assert_eq!((g.vel, g.cog), (227, 1016));
        assert_eq!((g.fix_type, g.eph, g.satellites_visible), (3, 30, 11));
    }

    #[test]
    fn ground_truth_and_odometry_while_moving_are_written_out_by_hand() {
        let site = hand_site();
        let s = hil_state(&site, &MOVING, 42);
        assert_eq!(s.time_usec, 42);
        // Level, yawed 30°: (cos 15°, 0, 0, sin 15°).
        let [w, qx, qy, qz] = s.attitude_quaternion;
        close(w, 0.965_925_83, 1e-7, "q.w");
        close(qz, 0.258_819_05, 1e-7, "q.z");
        assert_eq!((qx, qy), (0.0, 0.0));
        assert_eq!((s.lat, s.lon, s.alt), (470_000_778, 80_000_659, 500_000));
        assert_eq!((s.vx, s.vy, s.vz), (173, 100, 0));
        assert_eq!((s.ind_airspeed, s.true_airspeed), (0, 0));
        // mG of standard gravity: 0.5/9.80665 = 50.99 mG; −9.81/9.80665 = −1000.34 mG.
        assert_eq!((s.xacc, s.yacc, s.zacc), (51, 0, -1000));
        let o = odometry(&site, &MOVING, 43);
        assert_eq!(o.time_usec, 43);
        close(o.x, 8.660_254, 1e-6, "x");
        close(o.y, 5.0, 1e-6, "y");
        assert_eq!((o.z, o.vx, o.vy, o.vz), (0.0, 2.0, 0.0, 0.0));
        assert_eq!(o.q, s.attitude_quaternion);
        assert!(o.pose_covariance[0].is_nan() && o.velocity_covariance[0].is_nan());
        assert_eq!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
    }

    #[test]
    fn messages_built_by_hand_decode_to_the_axis_state() {
        let site = hand_site();
        // ODOMETRY at north 8.660254, east 5 (10 m along a 30° axis), 2 m/s forward.
        let o = ODOMETRY_DATA {
            x: 8.660_254,
            y: 5.0,
            vx: 2.0,
            ..Default::default()
        };
        let (x, v) = axis_from_odometry(&site, &o);
        assert!((x - 10.0).abs() < 1e-6 && (v - 2.0).abs() < 1e-9, "{x} {v}");
        // HIL_STATE_QUATERNION with the integers above: back to 10 m within its 1e-7° (1.1 cm
        // of latitude, 0.76 cm of longitude here), and 1.73·cos 30° + 1·sin 30° = 1.9982 m/s.
        let s = HIL_STATE_QUATERNION_DATA {
            lat: 470_000_778,
            lon: 80_000_659,
            vx: 173,
            vy: 100,
            ..Default::default()
        };
        let (x, v) = axis_from_state(&site, &s);
        assert!((x - 10.0).abs() < 0.01, "{x}");
        assert!((v - 1.998_224).abs() < 1e-6, "{v}");
    }
}
