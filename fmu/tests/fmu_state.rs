//! Serialized FMU states across releases and while hoisting (docs/fmu.md, FMU state).

use crane_fmu::Crane;
use fmi2::description::model_guid;
use fmi2::instance::Instance;
use fmi2::types::fmi2FMUstate;
use fmi2::variables::BaseType;
use fmi2::{FmuModel, Value};
use model_description::Causality;

fn instance() -> Box<Instance<Crane>> {
    let mut inst =
        Instance::<Crane>::new("state", &model_guid::<Crane>(), None, None, false).unwrap();
    inst.setup_experiment(None, 0.0, None).unwrap();
    inst.enter_initialization().unwrap();
    inst.exit_initialization().unwrap();
    inst
}

/// Every Real output, by name.
fn outputs(inst: &mut Instance<Crane>) -> Vec<(&'static str, f64)> {
    Crane::table()
        .iter()
        .filter(|v| v.causality == Causality::Output && matches!(v.value, Value::Real { .. }))
        .map(|v| {
            let mut x = [0.0];
            inst.get(
                BaseType::Real,
                &[v.value_reference],
                &mut x,
                |v, m| match v {
                    Value::Real { get, .. } => get(m),
                    _ => unreachable!(),
                },
            )
            .unwrap();
            (v.name, x[0])
        })
        .collect()
}

fn steps(inst: &mut Instance<Crane>, from: usize, to: usize) {
    for k in from..to {
        inst.do_step(k as f64 * 0.01, 0.01).unwrap();
    }
}

fn set_real(inst: &mut Instance<Crane>, name: &str, x: f64) {
    let v = Crane::table().iter().find(|v| v.name == name).unwrap();
    inst.set(
        BaseType::Real,
        &[v.value_reference],
        &[x],
        |v, m, x| match v {
            Value::Real { set, .. } => set.as_ref().map(|s| s(m, x)),
            _ => None,
        },
    )
    .unwrap();
}

/// A state the release before hoisting serialized at t = 25 s of the default gust run (payload
/// layout 1, format version 1, that release's GUID) loads into this FMU, and continuing from it
/// gives bit for bit what this FMU computes without the interruption (no hoisting: the same
/// equations), every output but `cable.tension`, whose formula changed (docs/hoisting.md §5),
/// and the run statistics (`stats.*`), which that layout did not have: they start empty at the
/// restored time.
#[test]
fn a_state_of_the_release_before_hoisting_still_loads() {
    let bytes = include_bytes!("data/state_layout1.bin");
    assert_eq!(&bytes[8..12], &1u32.to_le_bytes(), "a version-1 frame");
    let mut restored = instance();
    let mut slot: fmi2FMUstate = std::ptr::null_mut();
    restored.deserialize(bytes, &mut slot).unwrap();
    restored.set_state(slot).unwrap();
    assert_eq!(restored.time(), 25.0);
    steps(&mut restored, 2500, 2600);
    let mut straight = instance();
    steps(&mut straight, 0, 2600);
    let (a, b) = (outputs(&mut restored), outputs(&mut straight));
    assert!(a.len() > 50);
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        if *name != "cable.tension" && !name.starts_with("stats.") {
            assert_eq!(x.to_bits(), y.to_bits(), "{name}: {x} vs {y}");
        }
    }
    // The statistics of the restored run saw 25–26 s only: two tension samples a 20th of a
    // second apart, and the swing of that second.
    let get = |o: &[(&str, f64)], n: &str| o.iter().find(|(m, _)| *m == n).unwrap().1;
    assert_eq!(get(&a, "stats.tensionSamples"), 21.0);
    assert_eq!(get(&b, "stats.tensionSamples"), 521.0);
    assert!(get(&a, "stats.thetaPeak") < get(&b, "stats.thetaPeak"));
    // The hoist of a layout-1 state hangs at rest at cable.length.
    assert_eq!(get(&a, "cable.l"), 15.0);
    assert_eq!(get(&a, "cable.lDot"), 0.0);
    // A state of another GUID is still refused.
    let mut other = bytes.to_vec();
    other[17] ^= 1; // inside the GUID text
    let mut slot2: fmi2FMUstate = std::ptr::null_mut();
    assert!(restored.deserialize(&other, &mut slot2).is_err());
}

/// A state saved in the middle of a hoisting profile (during the first ramp) restores the drive
/// exactly: continuing, in the same instance and in a new one from the bytes, equals the run
/// that was never interrupted, bit for bit, every output.
#[test]
fn a_state_saved_while_hoisting_continues_bit_identically() {
    let mut a = instance();
    steps(&mut a, 0, 500);
    set_real(&mut a, "hoist.target", 25.0);
    steps(&mut a, 500, 630);
    let mut slot: fmi2FMUstate = std::ptr::null_mut();
    a.get_state(&mut slot).unwrap();
    let bytes = a.serialize(slot).unwrap();
    steps(&mut a, 630, 1200);
    let straight = outputs(&mut a);
    assert!(straight.iter().any(|(n, x)| *n == "cable.l" && *x > 17.5));

    a.set_state(slot).unwrap();
    steps(&mut a, 630, 1200);
    let mut b = instance();
    let mut slot_b: fmi2FMUstate = std::ptr::null_mut();
    b.deserialize(&bytes, &mut slot_b).unwrap();
    b.set_state(slot_b).unwrap();
    steps(&mut b, 630, 1200);
    for run in [outputs(&mut a), outputs(&mut b)] {
        for ((name, x), (_, y)) in run.iter().zip(&straight) {
            assert_eq!(x.to_bits(), y.to_bits(), "{name}: {x} vs {y}");
        }
    }
}

fn set_enumeration(inst: &mut Instance<Crane>, name: &str, code: i32) {
    let v = Crane::table().iter().find(|v| v.name == name).unwrap();
    inst.set(
        BaseType::Integer,
        &[v.value_reference],
        &[code],
        |v, m, x| match v {
            Value::Enumeration { set, .. } => set.as_ref().map(|s| s(m, x)),
            _ => None,
        },
    )
    .unwrap();
}

/// A state saved between two control instants of a sampled law (4.5 ms after one, with the
/// 10 ms period) restores the held F_C, the counters and the instants: continuing, in the same
/// instance and in a new one from the bytes, equals the uninterrupted run bit for bit — for the
/// LQR, and for the MPC while hoisting, whose solver is rebuilt in the restored instance (its
/// move depends on the model and the state alone).
#[test]
fn a_state_saved_between_control_instants_continues_bit_identically() {
    for (law, hoist) in [(2, false), (4, true)] {
        let mut a = instance();
        set_enumeration(&mut a, "ctrl.law", law);
        if hoist {
            set_real(&mut a, "hoist.target", 20.0);
        }
        steps(&mut a, 0, 2000);
        a.do_step(20.0, 0.0045).unwrap();
        let mut slot: fmi2FMUstate = std::ptr::null_mut();
        a.get_state(&mut slot).unwrap();
        let bytes = a.serialize(slot).unwrap();
        let more = |inst: &mut Instance<Crane>| {
            inst.do_step(20.0045, 0.0055).unwrap();
            for k in 2001..2600 {
                inst.do_step(k as f64 * 0.01, 0.01).unwrap();
            }
        };
        more(&mut a);
        let straight = outputs(&mut a);
        let get = |o: &[(&str, f64)], n: &str| o.iter().find(|(m, _)| *m == n).unwrap().1;
        assert_eq!(get(&straight, "ctrl.active"), f64::from(law));
        assert_eq!(get(&straight, "ctrl.updates"), 2601.0);
        a.set_state(slot).unwrap();
        more(&mut a);
        let mut b = instance();
        let mut slot_b: fmi2FMUstate = std::ptr::null_mut();
        b.deserialize(&bytes, &mut slot_b).unwrap();
        b.set_state(slot_b).unwrap();
        more(&mut b);
        for run in [outputs(&mut a), outputs(&mut b)] {
            for ((name, x), (_, y)) in run.iter().zip(&straight) {
                assert_eq!(x.to_bits(), y.to_bits(), "law {law} {name}: {x} vs {y}");
            }
        }
    }
}

/// The run statistics are part of the state: restored in the same instance and in a new one
/// from the bytes, a run continues to the statistics of the run never interrupted, bit for bit.
#[test]
fn the_run_statistics_are_part_of_the_state() {
    let mut a = instance();
    steps(&mut a, 0, 2500); // into the gust
    let mut slot: fmi2FMUstate = std::ptr::null_mut();
    a.get_state(&mut slot).unwrap();
    let bytes = a.serialize(slot).unwrap();
    steps(&mut a, 2500, 4000);
    let straight = outputs(&mut a);
    let stats: Vec<_> = straight
        .iter()
        .filter(|(n, _)| n.starts_with("stats."))
        .collect();
    assert!(stats.len() >= 12, "{stats:?}");
    let get = |o: &[(&str, f64)], n: &str| o.iter().find(|(m, _)| *m == n).unwrap().1;
    assert!(get(&straight, "stats.thetaPeak") > 0.01);
    assert!(get(&straight, "stats.settlingTime") > 20.0);

    a.set_state(slot).unwrap();
    steps(&mut a, 2500, 4000);
    let mut b = instance();
    let mut slot_b: fmi2FMUstate = std::ptr::null_mut();
    b.deserialize(&bytes, &mut slot_b).unwrap();
    b.set_state(slot_b).unwrap();
    steps(&mut b, 2500, 4000);
    for run in [outputs(&mut a), outputs(&mut b)] {
        for ((name, x), (_, y)) in run.iter().zip(&straight) {
            assert_eq!(x.to_bits(), y.to_bits(), "{name}: {x} vs {y}");
        }
    }
    // A reset starts a new run: its statistics are those of the initial point.
    a.reset().unwrap();
    a.setup_experiment(None, 0.0, None).unwrap();
    a.enter_initialization().unwrap();
    a.exit_initialization().unwrap();
    let fresh = outputs(&mut a);
    assert_eq!(get(&fresh, "stats.thetaPeak"), 0.0);
    assert_eq!(get(&fresh, "stats.tensionSamples"), 1.0);
}
