//! The argument checks of the generic layer's Co-Simulation calls, on the crane's instance
//! (fmu/fmi2/src/instance.rs; FMI 2.0.4 §2.1.6 and §4.2.2): fmi2SetupExperiment's start, stop and
//! tolerance, and fmi2DoStep's communication point and step size, each at its boundary: what
//! is refused says why and changes nothing, what is accepted goes on.

use crane_fmu::Crane;
use fmi2::description::model_guid;
use fmi2::instance::{Failure, Instance};
use fmi2::types::fmi2Status;

fn instance() -> Box<Instance<Crane>> {
    Instance::<Crane>::new("checks", &model_guid::<Crane>(), None, None, false).unwrap()
}

/// An instance initialised at t = 0 and ready to step.
fn started() -> Box<Instance<Crane>> {
    let mut c = instance();
    c.setup_experiment(None, 0.0, None).unwrap();
    c.enter_initialization().unwrap();
    c.exit_initialization().unwrap();
    c
}

/// The refusal's message, or a panic naming what was accepted instead.
fn refused(outcome: Result<fmi2Status, Failure>) -> String {
    match outcome {
        Err(Failure::Refused(m)) => m,
        other => panic!("accepted or failed instead of refused: {other:?}"),
    }
}

#[test]
fn setup_experiment_checks_start_stop_and_tolerance_at_their_boundaries() {
    let mut c = instance();
    assert!(refused(c.setup_experiment(None, f64::NAN, None)).contains("startTime"));
    assert!(refused(c.setup_experiment(None, f64::INFINITY, None)).contains("startTime"));
    // stop before start is refused, stop = start is a valid (empty) experiment.
    let e = refused(c.setup_experiment(None, 2.0, Some(1.999_999)));
    assert!(e.contains("stopTime"), "{e}");
    assert!(refused(c.setup_experiment(None, 0.0, Some(f64::NAN))).contains("stopTime"));
    assert!(refused(c.setup_experiment(None, 0.0, Some(f64::INFINITY))).contains("stopTime"));
    assert!(c.setup_experiment(None, 2.0, Some(2.0)).is_ok());
    for tol in [0.0, -1e-6, f64::NAN, f64::INFINITY] {
        let e = refused(c.setup_experiment(Some(tol), 0.0, None));
        assert!(e.contains("tolerance"), "{tol}: {e}");
    }
    assert!(c.setup_experiment(Some(1e-300), 0.0, Some(10.0)).is_ok());
    assert!(c.setup_experiment(Some(1e-6), 5.0, None).is_ok());
}

#[test]
fn do_step_checks_the_step_and_the_communication_point() {
    let mut c = started();
    for h in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        let e = refused(c.do_step(0.0, h));
        assert!(e.contains("communicationStepSize"), "{h}: {e}");
    }
    // At t = 0 the point may be off by rounding, 1e-9 of max(|t|, 1) = 1e-9 s, not more.
    let e = refused(c.do_step(2e-9, 0.01));
    assert!(e.contains("currentCommunicationPoint"), "{e}");
    assert!(refused(c.do_step(-2e-9, 0.01)).contains("currentCommunicationPoint"));
    assert!(refused(c.do_step(f64::NAN, 0.01)).contains("currentCommunicationPoint"));
    assert_eq!(c.time(), 0.0, "nothing moved");
    // Exactly at the allowance is still accepted.
    c.do_step(1e-9, 0.01).unwrap();
    assert!((c.time() - 0.01).abs() < 1e-15);
    // Further on the allowance is relative: at t = 1000 s, 1e-9 of it is 1e-6 s.
    c.do_step(0.01, 999.99).unwrap();
    assert!(c.do_step(1000.0 + 0.5e-6, 0.01).is_ok());
    let now = c.time();
    let e = refused(c.do_step(now + 2e-6, 0.01));
    assert!(e.contains("does not match"), "{e}");
}

/// A saved state's phase byte must be a phase of its interface (the high bit: Model Exchange):
/// a Co-Simulation state claiming event or continuous-time mode, or a Model Exchange one
/// claiming stepComplete or stepFailed, is refused even with a valid frame around it.
#[test]
fn a_state_whose_phase_is_not_of_its_interface_is_refused() {
    use fmi2::state::{decode, encode, Origin};
    use fmi2::FmuModel;
    let mut c = started();
    c.do_step(0.0, 0.01).unwrap();
    let mut slot: fmi2::types::fmi2FMUstate = std::ptr::null_mut();
    c.get_state(&mut slot).unwrap();
    let bytes = c.serialize(slot).unwrap();
    let guid = model_guid::<Crane>();
    let origin = Origin {
        magic: &Crane::STATE_MAGIC,
        model: Crane::MODEL_NAME,
        guid: &guid,
        layout: Crane::STATE_LAYOUT,
        earlier: Crane::EARLIER_STATES,
    };
    let frame = decode(origin, &bytes).unwrap();
    assert_eq!(frame.phase, 2, "stepComplete, Co-Simulation");
    // The same payload with other phase bytes: 7 and 8 are Model Exchange's own phases, 0x80 | 2
    // and 0x80 | 3 Co-Simulation's under the Model Exchange bit.
    for phase in [7u8, 8, 0x82, 0x83] {
        let forged = encode(origin, phase, frame.payload);
        let mut out: fmi2::types::fmi2FMUstate = std::ptr::null_mut();
        let e = refused(c.deserialize(&forged, &mut out));
        assert!(e.contains("phase"), "{phase:#x}: {e}");
        assert!(out.is_null());
    }
    // The genuine bytes still load.
    let mut out: fmi2::types::fmi2FMUstate = std::ptr::null_mut();
    c.deserialize(&bytes, &mut out).unwrap();
    assert!(!out.is_null());
    c.free_state(&mut out).unwrap();
    c.free_state(&mut slot).unwrap();
}
