//! The argument checks of the generic layer's Co-Simulation calls, on the crane's instance
//! (fmu/fmi2/src/instance.rs; FMI 2.0.4 §2.1.6 and §4.2.2): fmi2SetupExperiment's start, stop and
//! tolerance, and fmi2DoStep's communication point and step size, each at its boundary: what
//! is refused says why and changes nothing, what is accepted goes on.

mod common;

use common::vr;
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
fn refused<T: std::fmt::Debug>(outcome: Result<T, Failure>) -> String {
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

/// What the master's logger received: (status, category, message), in order.
#[derive(Default)]
struct Received(std::sync::Mutex<Vec<(fmi2Status, String, String)>>);

impl Received {
    /// The messages received since the last call.
    fn take(&self) -> Vec<(fmi2Status, String, String)> {
        std::mem::take(&mut *self.0.lock().unwrap())
    }
}

/// The master's logger, non-variadic: the layer calls it with the five fixed arguments only,
/// which the SysV x86-64 and AAPCS64 ABIs pass exactly as a variadic call's (fmu/tests/handles.rs).
extern "C" fn record(
    env: *mut std::ffi::c_void,
    _name: fmi2::types::fmi2String,
    status: fmi2Status,
    category: fmi2::types::fmi2String,
    message: fmi2::types::fmi2String,
) {
    // SAFETY: env is the `Received` the test passed as componentEnvironment, alive while the
    // instance is; category and message are the layer's NUL-terminated strings.
    let (received, category, message) = unsafe {
        (
            &*(env as *const Received),
            std::ffi::CStr::from_ptr(category)
                .to_string_lossy()
                .into_owned(),
            std::ffi::CStr::from_ptr(message)
                .to_string_lossy()
                .into_owned(),
        )
    };
    received.0.lock().unwrap().push((status, category, message));
}

/// A Co-Simulation instance whose master logs into `received`.
fn logged(received: &Received, logging_on: bool) -> Box<Instance<Crane>> {
    type Variadic = unsafe extern "C" fn(
        fmi2::types::fmi2ComponentEnvironment,
        fmi2::types::fmi2String,
        fmi2Status,
        fmi2::types::fmi2String,
        fmi2::types::fmi2String,
        ...
    );
    // SAFETY: see `record`: the layer calls it with the fixed arguments only.
    let logger = unsafe {
        std::mem::transmute::<extern "C" fn(_, _, _, _, _), Variadic>(
            record as extern "C" fn(_, _, _, _, _),
        )
    };
    let callbacks = fmi2::types::fmi2CallbackFunctions {
        logger: Some(logger),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: received as *const Received as *mut std::ffi::c_void,
    };
    Instance::<Crane>::new(
        "logged",
        &model_guid::<Crane>(),
        None,
        Some(callbacks),
        logging_on,
    )
    .unwrap()
}

/// FMI 2.0.4 §2.1.5: loggingOn and fmi2SetDebugLogging's categories filter what the master is
/// sent, except that a Discard, Error or Fatal is always sent (each explains a status the master
/// must act on). An empty category list enables every category; `logAll` enables them too; an
/// unknown category is refused and changes nothing. A `%` is sent as `%%` (masters printf it).
#[test]
fn the_log_filter_sends_the_enabled_categories_and_every_failure() {
    use fmi2Status::*;
    let events = |texts: &[&str]| -> Vec<(fmi2Status, String, String)> {
        texts
            .iter()
            .map(|t| (fmi2OK, "logEvents".to_string(), t.to_string()))
            .collect()
    };
    let r = Received::default();
    let mut c = logged(&r, false);
    c.log_event("off");
    c.log(fmi2Warning, "logStatusWarning", "off");
    c.log(fmi2Discard, "logStatusDiscard", "d");
    c.log(fmi2Error, "logStatusError", "e");
    c.log(fmi2Fatal, "logStatusFatal", "f");
    let failures = |r: &Received| {
        r.take()
            .into_iter()
            .map(|(s, _, m)| (s, m))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        failures(&r),
        [
            (fmi2Discard, "d".to_string()),
            (fmi2Error, "e".to_string()),
            (fmi2Fatal, "f".to_string())
        ],
        "logging off: the failures only"
    );
    let mut on = logged(&r, true);
    on.log_event("every category is on at instantiation");
    assert_eq!(r.take(), events(&["every category is on at instantiation"]));
    on.set_debug_logging(true, &[c"logStatusWarning"]).unwrap();
    on.log_event("filtered out");
    on.log(fmi2Warning, "logStatusWarning", "w");
    assert_eq!(
        r.take(),
        [(fmi2Warning, "logStatusWarning".to_string(), "w".to_string())]
    );
    on.set_debug_logging(true, &[c"logAll"]).unwrap();
    on.log_event("logAll");
    on.set_debug_logging(true, &[]).unwrap();
    on.log_event("an empty list");
    assert_eq!(r.take(), events(&["logAll", "an empty list"]));
    let e = refused(on.set_debug_logging(false, &[c"logNothing"]));
    assert!(e.contains("unknown log category 'logNothing'"), "{e}");
    on.log_event("still on");
    assert_eq!(
        r.take(),
        events(&["still on"]),
        "the refused call changed nothing"
    );
    on.set_debug_logging(false, &[]).unwrap();
    on.log_event("off again");
    on.log(fmi2Error, "logStatusError", "100 % refused");
    assert_eq!(
        r.take(),
        [(
            fmi2Error,
            "logStatusError".to_string(),
            "100 %% refused".to_string()
        )]
    );
    // A refusal reaches the master through `finish`, as an Error of logStatusError.
    let outcome = c.do_step(0.0, 0.0);
    let status = c.finish("fmi2DoStep", outcome);
    assert_eq!(status, fmi2Error);
    let got = r.take();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!((got[0].0, got[0].1.as_str()), (fmi2Error, "logStatusError"));
    assert!(got[0].2.starts_with("fmi2DoStep: "), "{got:?}");
}

fn set_real(c: &mut Instance<Crane>, name: &str, x: f64) -> Result<fmi2Status, Failure> {
    use fmi2::Value;
    c.set(
        fmi2::variables::BaseType::Real,
        &[vr(name)],
        &[x],
        |v, m, x| match v {
            Value::Real { set, .. } => set.as_ref().map(|s| s(m, x)),
            _ => None,
        },
    )
}

/// fmi2SetReal refused says why (FMI 2.0.4 §3.2.3, §4.2.4): a fixed parameter after
/// initialisation, a tunable one in continuous-time mode (it waits for event mode), an output
/// ever. A tunable parameter between steps and an input in continuous-time mode are set.
#[test]
fn set_refuses_with_the_rule_that_applies() {
    let mut c = started();
    let e = refused(set_real(&mut c, "load.m", 2000.0));
    assert!(
        e.contains("a fixed parameter cannot change after initialization"),
        "{e}"
    );
    let e = refused(set_real(&mut c, "cable.theta", 0.1));
    assert!(e.contains("only parameters and inputs can be set"), "{e}");
    set_real(&mut c, "ctrl.kpTheta", 200.0).unwrap();
    let mut me = model_exchange();
    me.enter_continuous_time_mode().unwrap();
    let e = refused(set_real(&mut me, "ctrl.kpTheta", 200.0));
    assert!(
        e.contains("in event mode, not in continuous-time mode"),
        "{e}"
    );
    let e = refused(set_real(&mut me, "load.m", 2000.0));
    assert!(
        e.contains("in event mode, not in continuous-time mode"),
        "{e}"
    );
    set_real(&mut me, "in.Fgust", 50.0).unwrap();
    me.enter_event_mode().unwrap();
    set_real(&mut me, "ctrl.kpTheta", 200.0).unwrap();
}

/// A Model Exchange instance in event mode after initialisation.
fn model_exchange() -> Box<Instance<Crane>> {
    let mut c = Instance::<Crane>::with_interface(
        fmi2::Interface::ModelExchange,
        "me",
        &model_guid::<Crane>(),
        None,
        None,
        false,
    )
    .unwrap();
    c.setup_experiment(None, 0.0, None).unwrap();
    c.enter_initialization().unwrap();
    c.exit_initialization().unwrap();
    c
}

/// fmi2GetDirectionalDerivative's value references (FMI 2.0.4 §3.2.2, §2.2.8): an unknown is
/// an output or a state derivative, or in initialisation mode also a calculated parameter; a
/// known is an input or a state; the seed is finite. Each refusal names the variable and the
/// rule; what passes the layer reaches the model (which computes it or says why not).
#[test]
fn directional_derivative_takes_outputs_and_derivatives_of_states_and_inputs() {
    use fmi2::FmuModel;
    let derivative = |c: &mut Instance<Crane>, unknown: &str, known: &str, seed: f64| {
        let mut out = [f64::NAN];
        c.directional_derivative(&[vr(unknown)], &[vr(known)], &[seed], &mut out)
            .map(|_| out[0])
    };
    let mut c = instance();
    c.setup_experiment(None, 0.0, None).unwrap();
    c.enter_initialization().unwrap();
    let inertia = Crane::table()
        .iter()
        .find(|v| v.causality == model_description::Causality::CalculatedParameter)
        .expect("a calculated parameter")
        .name;
    // Initialisation mode: a calculated parameter is an initial unknown the layer lets through
    // to the model, which says a parameter has no derivative here (the crane's own reason).
    let e = refused(derivative(&mut c, inertia, "in.Fgust", 1.0));
    assert!(
        e.contains(&format!("no directional derivative of {inertia}")) && e.contains("parameter"),
        "{e}"
    );
    let e = refused(derivative(&mut c, "load.m", "in.Fgust", 1.0));
    assert!(
        e.contains("unknown load.m") && e.contains("or an initial unknown"),
        "{e}"
    );
    c.exit_initialization().unwrap();
    let e = refused(derivative(&mut c, inertia, "in.Fgust", 1.0));
    assert!(e.contains(&format!("unknown {inertia}")), "{e}");
    assert!(
        !e.contains("initial unknown"),
        "not in initialisation mode: {e}"
    );
    let e = refused(derivative(&mut c, "load.m", "in.Fgust", 1.0));
    assert!(e.contains("is not an output or a state derivative"), "{e}");
    // An output of an input and of a state, and a state's derivative of a state.
    let state = Crane::STATES[3];
    assert!(derivative(&mut c, "cable.theta", "in.Fgust", 1.0)
        .unwrap()
        .is_finite());
    assert!(derivative(&mut c, "cable.theta", state.name, 1.0)
        .unwrap()
        .is_finite());
    let d = derivative(&mut c, state.derivative, state.name, 1.0).unwrap();
    assert!(d.is_finite());
    let e = refused(derivative(&mut c, "cable.theta", "cable.tension", 1.0));
    assert!(
        e.contains("known cable.tension") && e.contains("not an input or a continuous state"),
        "{e}"
    );
    let e = refused(derivative(&mut c, "cable.theta", "in.Fgust", f64::NAN));
    assert!(e.contains("seed value NaN is not finite"), "{e}");
}
