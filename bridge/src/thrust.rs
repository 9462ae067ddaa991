//! Thruster commands to the airship force (F_Ax, F_Ay): HIL_ACTUATOR_CONTROLS (lockstep), and
//! ACTUATOR_OUTPUT_STATUS or SERVO_OUTPUT_RAW (real time) through the configured channel map;
//! each channel pushes along its axis (x along the airship, y a lateral thruster).

use mavlink::dialects::ardupilotmega::{
    HilActuatorControlsFlags, MavMessage, MavModeFlag, HIL_ACTUATOR_CONTROLS_DATA,
};

use crate::config::{Channel, Thrust, ThrustSource, ThrustUnits};

/// (F_Ax, F_Ay): each Σ newtons · clamp((u − zero)/(full − zero), −1, 1) over the channels of
/// that axis; a missing or non-finite control is no thrust.
pub fn force(t: &Thrust, controls: impl Fn(usize) -> Option<f64>) -> [f64; 2] {
    let mut f = [0.0; 2];
    for c in &t.channels {
        let push = match controls(c.index).filter(|u| u.is_finite()) {
            Some(u) => c.newtons * ((u - c.zero) / (c.full - c.zero)).clamp(-1.0, 1.0),
            None => 0.0,
        };
        f[c.axis as usize] += push;
    }
    f
}

/// The control that gives `force` on channel `c` (the inverse of [`force`] for one channel, within
/// its range).
pub fn control(c: &Channel, force: f64) -> f64 {
    c.zero + (c.full - c.zero) * (force / c.newtons).clamp(-1.0, 1.0)
}

/// The HIL_ACTUATOR_CONTROLS `controls` that give `force` = (F_Ax, F_Ay) through the whole
/// map: each channel its share, newtons / Σ newtons of its axis, of that axis' force (unused
/// outputs 0). The inverse of [`force`] within the map's range.
pub fn controls_for(t: &Thrust, force: [f64; 2]) -> [f32; 16] {
    let mut total = [0.0; 2];
    for c in &t.channels {
        total[c.axis as usize] += c.newtons;
    }
    let mut controls = [0.0f32; 16];
    for c in &t.channels {
        let k = c.axis as usize;
        let share = if total[k] != 0.0 {
            c.newtons / total[k]
        } else {
            0.0
        };
        controls[c.index] = control(c, force[k] * share) as f32;
    }
    controls
}

/// A PWM pulse (µs) as a control in −1…1.
pub fn pwm_to_control(t: &Thrust, pwm: f64) -> f64 {
    ((pwm - t.pwm_centre) / (t.pwm_max - t.pwm_centre)).clamp(-1.0, 1.0)
}

/// What one HIL_ACTUATOR_CONTROLS says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    pub time_usec: u64,
    pub lockstep: bool,
    pub armed: bool,
    /// (F_Ax, F_Ay), N: zero while disarmed.
    pub force: [f64; 2],
}

/// Whether the autopilot says it is armed (the SAFETY_ARMED bit of `mode`).
pub fn armed(m: &HIL_ACTUATOR_CONTROLS_DATA) -> bool {
    m.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

pub fn from_hil(t: &Thrust, m: &HIL_ACTUATOR_CONTROLS_DATA) -> Command {
    let armed = armed(m);
    Command {
        time_usec: m.time_usec,
        lockstep: m
            .flags
            .contains(HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP),
        armed,
        force: if armed {
            force(t, |i| m.controls.get(i).map(|&u| f64::from(u)))
        } else {
            [0.0; 2]
        },
    }
}

/// (F_Ax, F_Ay) from a real-time command message of the configured source, if `msg` is one.
pub fn from_realtime(t: &Thrust, msg: &MavMessage) -> Option<[f64; 2]> {
    match (t.source, msg) {
        (ThrustSource::ActuatorOutputStatus, MavMessage::ACTUATOR_OUTPUT_STATUS(m)) => {
            Some(force(t, |i| {
                // `active` is the number of outputs in use (PX4: actuator_outputs.noutputs).
                let active = (i as u32) < m.active;
                let v = f64::from(*m.actuator.get(i)?);
                active.then_some(match t.units {
                    ThrustUnits::Normalized => v,
                    ThrustUnits::Pwm => pwm_to_control(t, v),
                })
            }))
        }
        (ThrustSource::ServoOutputRaw, MavMessage::SERVO_OUTPUT_RAW(m))
            if m.port == t.servo_port =>
        {
            let raw = [
                m.servo1_raw,
                m.servo2_raw,
                m.servo3_raw,
                m.servo4_raw,
                m.servo5_raw,
                m.servo6_raw,
                m.servo7_raw,
                m.servo8_raw,
                m.servo9_raw,
                m.servo10_raw,
                m.servo11_raw,
                m.servo12_raw,
                m.servo13_raw,
                m.servo14_raw,
                m.servo15_raw,
                m.servo16_raw,
            ];
            // 0 µs: the channel is not driven.
            Some(force(t, |i| {
                raw.get(i)
                    .filter(|&&p| p != 0)
                    .map(|&p| pwm_to_control(t, f64::from(p)))
            }))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Axis;
    use mavlink::dialects::ardupilotmega::{ACTUATOR_OUTPUT_STATUS_DATA, SERVO_OUTPUT_RAW_DATA};

    #[test]
    fn channels_scale_clamp_and_sum() {
        let t = Thrust {
            channels: vec![
                Channel {
                    index: 0,
                    newtons: 500.0,
                    zero: 0.0,
                    full: 1.0,
                    axis: Axis::X,
                },
                Channel {
                    index: 2,
                    newtons: -100.0,
                    zero: 0.0,
                    full: 1.0,
                    axis: Axis::X,
                },
                // A lateral thruster: its own sum.
                Channel {
                    index: 1,
                    newtons: 80.0,
                    zero: 0.0,
                    full: 1.0,
                    axis: Axis::Y,
                },
            ],
            ..Thrust::default()
        };
        let c = [0.5, -0.25, 2.0];
        assert_eq!(force(&t, |i| c.get(i).copied()), [250.0 - 100.0, -20.0]);
        assert_eq!(force(&t, |_| Some(f64::NAN)), [0.0, 0.0]);
        // The stand-in's inverse, per axis.
        let u = controls_for(&t, [100.0, 40.0]);
        let back = force(&t, |i| Some(f64::from(u[i])));
        assert!(
            (back[0] - 100.0).abs() < 1e-4 && (back[1] - 40.0).abs() < 1e-4,
            "{back:?}"
        );
    }

    #[test]
    fn px4_reversible_motors_give_no_thrust_at_one_half_and_their_sum_from_two_channels() {
        // PX4's cloudship: MAIN1 and MAIN2 in 0…1 with 0.5 stopped (thrust = 2u − 1).
        let half = |index| Channel {
            index,
            newtons: 250.0,
            zero: 0.5,
            full: 1.0,
            axis: Axis::X,
        };
        let t = Thrust {
            channels: vec![half(0), half(1)],
            ..Thrust::default()
        };
        let f = |u0: f64, u1: f64| force(&t, |i| [u0, u1].get(i).copied())[0];
        assert_eq!(f(0.5, 0.5), 0.0);
        assert_eq!(f(1.0, 1.0), 500.0);
        assert_eq!(f(0.0, 0.0), -500.0);
        assert_eq!(f(0.75, 0.5), 125.0);
        // Beyond the range: clamped to full thrust.
        assert_eq!(f(2.0, -3.0), 0.0);
        // The stand-in's inverse fills every channel: MAIN1 and MAIN2 share the force.
        for want in [-320.0, -1.5, 0.0, 60.0, 499.0] {
            let c = controls_for(&t, [want, 0.0]);
            let got = force(&t, |i| Some(f64::from(c[i])))[0];
            assert!((got - want).abs() < 1e-4, "{want} -> {got}");
        }
        assert_eq!(controls_for(&t, [0.0; 2])[..2], [0.5, 0.5]);
        // The stand-in's inverse gives back the force on one channel.
        assert_eq!(control(&half(0), 125.0), 0.75);
        assert_eq!(control(&half(0), -250.0), 0.0);
        assert_eq!(
            force(&t, |i| (i == 0)
                .then(|| control(&half(0), 60.0))
                .or(Some(0.5)))[0],
            60.0
        );
    }

    #[test]
    fn disarmed_controls_give_no_thrust_and_flags_are_read() {
        let t = Thrust::default();
        let mut m = HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: 5,
            flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
            mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            ..Default::default()
        };
        m.controls[0] = -0.25;
        assert_eq!(
            from_hil(&t, &m),
            Command {
                time_usec: 5,
                lockstep: true,
                armed: true,
                force: [-125.0, 0.0]
            }
        );
        m.mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        m.flags = HilActuatorControlsFlags::empty();
        let c = from_hil(&t, &m);
        assert_eq!((c.armed, c.lockstep, c.force), (false, false, [0.0; 2]));
    }

    #[test]
    fn real_time_messages_map_through_the_configured_source_and_units() {
        let mut t = Thrust::default();
        // PX4 sends the number of outputs in use: 8 here, channel 0 among them.
        let mut a = ACTUATOR_OUTPUT_STATUS_DATA {
            active: 8,
            ..Default::default()
        };
        a.actuator[0] = 0.5;
        let msg = MavMessage::ACTUATOR_OUTPUT_STATUS(a.clone());
        assert_eq!(from_realtime(&t, &msg), Some([250.0, 0.0]));
        a.active = 0; // not active: no thrust
        assert_eq!(
            from_realtime(&t, &MavMessage::ACTUATOR_OUTPUT_STATUS(a.clone())),
            Some([0.0, 0.0])
        );
        t.units = ThrustUnits::Pwm;
        a.active = 1;
        a.actuator[0] = 1750.0;
        assert_eq!(
            from_realtime(&t, &MavMessage::ACTUATOR_OUTPUT_STATUS(a)),
            Some([250.0, 0.0])
        );
        let servo = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            servo1_raw: 1250,
            ..Default::default()
        });
        assert_eq!(from_realtime(&t, &servo), None, "not the configured source");
        t.source = ThrustSource::ServoOutputRaw;
        assert_eq!(from_realtime(&t, &servo), Some([-250.0, 0.0]));
        // 0 µs: not driven, no thrust (as a pulse it would be full reverse, −500 N).
        let undriven = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA::default());
        assert_eq!(from_realtime(&t, &undriven), Some([0.0, 0.0]));
        // AUX (port 1) does not overwrite MAIN.
        let aux = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            port: 1,
            servo1_raw: 2000,
            ..Default::default()
        });
        assert_eq!(from_realtime(&t, &aux), None);
    }
}
