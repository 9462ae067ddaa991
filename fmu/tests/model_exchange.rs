//! Model Exchange through the C functions of the layer (the generic functions the exported
//! symbols forward to, docs/fmu.md, Model Exchange): the state machine's refusals, pointer and
//! length checks, the interface checks, an explicit RK4 loop through fmi2GetDerivatives against
//! Co-Simulation, and the time events of the hoist drive and of a sampled law.

use std::ffi::{c_char, c_void, CStr, CString};
use std::sync::Mutex;

mod common;

use common::vr;
use crane_fmu::Crane;
use crane_model::Enumerated;
use fmi2::description::model_guid;
use fmi2::functions::*;
use fmi2::types::*;
use fmi2::FmuModel;
use fmi2Status::*;

/// The master's logger, non-variadic: the layer calls the logger with its five fixed arguments
/// only (every `%` escaped), and on the SysV x86-64 and AAPCS64 Linux ABIs the fixed arguments of
/// a variadic call are passed exactly as those of this function.
extern "C" fn logger(
    env: *mut c_void,
    _name: fmi2String,
    _status: fmi2Status,
    _category: fmi2String,
    message: fmi2String,
) {
    // SAFETY: env is the Mutex this test passed as componentEnvironment, alive while the
    // instance is; message is the layer's NUL-terminated string.
    let (log, text) = unsafe {
        (
            &*(env as *const Mutex<Vec<String>>),
            CStr::from_ptr(message).to_string_lossy().into_owned(),
        )
    };
    log.lock().unwrap().push(text);
}

/// An instance created through fmi2Instantiate, with its log.
struct Fmu {
    c: fmi2Component,
    log: Box<Mutex<Vec<String>>>,
}

type Logger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

fn instantiate(kind: i32) -> Option<Fmu> {
    let log = Box::new(Mutex::new(Vec::new()));
    // SAFETY: see `logger`: the layer calls it with the fixed arguments only.
    let logger: Logger = unsafe {
        std::mem::transmute::<extern "C" fn(_, _, _, _, _), Logger>(
            logger as extern "C" fn(_, _, _, _, _),
        )
    };
    let callbacks = fmi2CallbackFunctions {
        logger: Some(logger),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: &*log as *const Mutex<Vec<String>> as *mut c_void,
    };
    let guid = CString::new(model_guid::<Crane>()).unwrap();
    // SAFETY: valid strings and callbacks for the call.
    let c = unsafe {
        fmi2Instantiate::<Crane>(
            c"me".as_ptr(),
            kind,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            FMI2_FALSE,
            FMI2_TRUE,
        )
    };
    (!c.is_null()).then_some(Fmu { c, log })
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: the instance this test created.
        unsafe { fmi2FreeInstance::<Crane>(self.c) };
    }
}

const NX: usize = 8;

impl Fmu {
    fn me() -> Fmu {
        instantiate(FMI2_MODEL_EXCHANGE).expect("ME instance")
    }

    fn log_len(&self) -> usize {
        self.log.lock().unwrap().len()
    }

    fn last_log(&self) -> String {
        self.log.lock().unwrap().last().cloned().unwrap_or_default()
    }

    fn ok(&self, status: fmi2Status) {
        assert_eq!(status, fmi2OK, "{}", self.last_log());
    }

    fn set_real(&self, name: &str, x: f64) {
        // SAFETY: one vr and one value.
        self.ok(unsafe { fmi2SetReal::<Crane>(self.c, &vr(name), 1, &x) });
    }

    fn set_int(&self, name: &str, x: i32) {
        // SAFETY: one vr and one value.
        self.ok(unsafe { fmi2SetInteger::<Crane>(self.c, &vr(name), 1, &x) });
    }

    fn set_bool(&self, name: &str, x: bool) {
        let b = x as fmi2Boolean;
        // SAFETY: one vr and one value.
        self.ok(unsafe { fmi2SetBoolean::<Crane>(self.c, &vr(name), 1, &b) });
    }

    fn real(&self, name: &str) -> f64 {
        let mut x = f64::NAN;
        // SAFETY: one vr and one value.
        self.ok(unsafe { fmi2GetReal::<Crane>(self.c, &vr(name), 1, &mut x) });
        x
    }

    fn setup_and_initialise(&self, edit: impl FnOnce(&Fmu)) {
        // SAFETY: the instance's own calls.
        unsafe {
            self.ok(fmi2SetupExperiment::<Crane>(self.c, 0, 0.0, 0.0, 0, 0.0));
            self.ok(fmi2EnterInitializationMode::<Crane>(self.c));
        }
        edit(self);
        // SAFETY: the instance's own call.
        self.ok(unsafe { fmi2ExitInitializationMode::<Crane>(self.c) });
    }

    fn new_discrete_states(&self) -> fmi2EventInfo {
        let mut info = fmi2EventInfo::default();
        // SAFETY: one event info.
        self.ok(unsafe { fmi2NewDiscreteStates::<Crane>(self.c, &mut info) });
        assert_eq!(info.new_discrete_states_needed, FMI2_FALSE);
        assert_eq!(info.terminate_simulation, FMI2_FALSE);
        info
    }

    fn next_event(info: &fmi2EventInfo) -> Option<f64> {
        (info.next_event_time_defined != FMI2_FALSE).then_some(info.next_event_time)
    }

    fn states(&self) -> [f64; NX] {
        let mut x = [0.0; NX];
        // SAFETY: nx values.
        self.ok(unsafe { fmi2GetContinuousStates::<Crane>(self.c, x.as_mut_ptr(), NX) });
        x
    }

    fn set_states(&self, x: &[f64; NX]) {
        // SAFETY: nx values.
        self.ok(unsafe { fmi2SetContinuousStates::<Crane>(self.c, x.as_ptr(), NX) });
    }

    fn set_time(&self, t: f64) {
        // SAFETY: the instance's own call.
        self.ok(unsafe { fmi2SetTime::<Crane>(self.c, t) });
    }

    fn derivatives(&self) -> [f64; NX] {
        let mut dx = [0.0; NX];
        // SAFETY: nx values.
        self.ok(unsafe { fmi2GetDerivatives::<Crane>(self.c, dx.as_mut_ptr(), NX) });
        dx
    }

    fn f(&self, t: f64, x: &[f64; NX]) -> [f64; NX] {
        self.set_time(t);
        self.set_states(x);
        self.derivatives()
    }

    /// One classical RK4 step of h from (t, x), the point accepted at its end.
    fn rk4(&self, t: f64, x: &[f64; NX], h: f64) -> [f64; NX] {
        let add = |a: &[f64; NX], k: &[f64; NX], s: f64| std::array::from_fn(|i| a[i] + s * k[i]);
        let k1 = self.f(t, x);
        let k2 = self.f(t + h / 2.0, &add(x, &k1, h / 2.0));
        let k3 = self.f(t + h / 2.0, &add(x, &k2, h / 2.0));
        let k4 = self.f(t + h, &add(x, &k3, h));
        let y =
            std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        self.set_time(t + h);
        self.set_states(&y);
        let (mut enter, mut stop) = (FMI2_TRUE, FMI2_TRUE);
        // SAFETY: two booleans.
        self.ok(unsafe {
            fmi2CompletedIntegratorStep::<Crane>(self.c, FMI2_TRUE, &mut enter, &mut stop)
        });
        assert_eq!((enter, stop), (FMI2_FALSE, FMI2_FALSE));
        y
    }

    /// fmi2EnterEventMode, the event update, fmi2EnterContinuousTimeMode: the next time event.
    fn event(&self) -> Option<f64> {
        // SAFETY: the instance's own call.
        self.ok(unsafe { fmi2EnterEventMode::<Crane>(self.c) });
        let info = self.new_discrete_states();
        // SAFETY: the instance's own call.
        self.ok(unsafe { fmi2EnterContinuousTimeMode::<Crane>(self.c) });
        Fmu::next_event(&info)
    }

    /// RK4 with steps of at most h from 0 to `stop`, cut at every time event: the event times.
    fn run_rk4(&self, stop: f64, h: f64) -> Vec<f64> {
        let mut next = Fmu::next_event(&self.new_discrete_states());
        // SAFETY: the instance's own call.
        self.ok(unsafe { fmi2EnterContinuousTimeMode::<Crane>(self.c) });
        let mut events = Vec::new();
        let (mut t, mut x) = (0.0, self.states());
        let mut k = 0u64;
        while t < stop - 1e-12 {
            // The grid k h, cut at the events (as fmpy cuts its output grid).
            let grid = ((k + 1) as f64 * h).min(stop);
            let end = match next {
                Some(te) if te < grid - 1e-12 => te,
                _ => grid,
            };
            x = self.rk4(t, &x, end - t);
            t = end;
            if (t - grid).abs() <= 1e-12 {
                k += 1;
            }
            if next.is_some_and(|te| (te - t).abs() <= 1e-9 * t.max(1.0)) {
                events.push(t);
                next = self.event();
            }
        }
        events
    }
}

/// The Co-Simulation run of the same setup: the states at `stop`, stepped by h.
fn cs_states(edit: impl FnOnce(&Fmu), stop: f64, h: f64) -> ([f64; NX], Fmu) {
    let fmu = instantiate(FMI2_CO_SIMULATION).unwrap();
    fmu.setup_and_initialise(edit);
    let n = (stop / h).round() as usize;
    for k in 0..n {
        // SAFETY: the instance's own call.
        fmu.ok(unsafe { fmi2DoStep::<Crane>(fmu.c, k as f64 * h, h, FMI2_TRUE) });
    }
    let names = [
        "airship.x",
        "cuboid.x",
        "cable.theta",
        "cable.delta",
        "airship.v",
        "cuboid.v",
        "cable.omega",
        "cable.deltaDot",
    ];
    (std::array::from_fn(|i| fmu.real(names[i])), fmu)
}

/// max_i |a_i − b_i| / nominal_i.
fn scaled_error(a: &[f64; NX], b: &[f64; NX]) -> f64 {
    (0..NX)
        .map(|i| (a[i] - b[i]).abs() / crane_fmu::NOMINALS[i])
        .fold(0.0, f64::max)
}

/// The paper's gust scenario by RK4 through fmi2GetDerivatives (h = 5 ms, 30 s: through the
/// gust and the swing it starts) matches Co-Simulation's DP5(4) at its tolerance: the states
/// within 1e-9 of their nominals (measured 1.6e-11). Outputs read in continuous-time mode are the states set and
/// the derivatives given.
#[test]
fn rk4_through_get_derivatives_matches_co_simulation() {
    let me = Fmu::me();
    me.setup_and_initialise(|_| {});
    let events = me.run_rk4(30.0, 0.005);
    assert!(
        events.is_empty(),
        "the PD law and no hoisting: no time event"
    );
    let x = me.states();
    let (cs, _) = cs_states(|_| {}, 30.0, 0.01);
    let err = scaled_error(&x, &cs);
    eprintln!("ME RK4 vs CS: {err:e} of the nominals");
    assert!(err < 1e-9, "ME RK4 vs CS: {err:e} of the nominals");
    assert!(x[2].abs() > 0.01, "the gust made the cable swing: {}", x[2]);
    // Outputs in continuous-time mode reflect the state and time just set.
    let mut y = x;
    y[0] += 0.25;
    me.set_time(30.0);
    me.set_states(&y);
    assert_eq!(me.real("airship.x"), y[0]);
    let dx = me.derivatives();
    assert_eq!(me.real("airship.a"), dx[4]);
    assert_eq!(me.real("cable.deltaDdot"), dx[7]);
    // The run statistics observed the accepted points.
    assert!(me.real("stats.thetaPeak") >= x[2].abs() * 0.99);
}

/// Hoisting from 15 m to 25 m (hoist.internal, hoist.target): the time events are the drive's
/// switching instants, each reported at the previous event; RK4 cut at them matches
/// Co-Simulation, which cuts its own steps there.
#[test]
fn hoist_switches_are_time_events() {
    let edit = |f: &Fmu| {
        f.set_bool("hoist.internal", true);
        f.set_real("hoist.target", 25.0);
    };
    let me = Fmu::me();
    me.setup_and_initialise(edit);
    let events = me.run_rk4(30.0, 0.005);
    // The drive's own switching instants (the model library's Drive).
    let mut params = crane_model::Params::default();
    params.hoist.internal = true;
    params.hoist.target = Some(25.0);
    let sim = crane_model::Simulation::new(params).unwrap();
    let switches: Vec<f64> = sim.drive().segments()[1..]
        .iter()
        .map(|s| s.t)
        .filter(|&t| t < 30.0)
        .collect();
    assert!(switches.len() >= 2, "{switches:?}");
    assert_eq!(events, switches);
    assert!(
        (me.real("cable.l") - 25.0).abs() < 1e-9,
        "{}",
        me.real("cable.l")
    );
    let (cs, _) = cs_states(edit, 30.0, 0.01);
    let err = scaled_error(&me.states(), &cs);
    eprintln!("ME RK4 vs CS while hoisting: {err:e} of the nominals");
    assert!(
        err < 1e-9,
        "ME RK4 vs CS while hoisting: {err:e} of the nominals"
    );
}

/// ctrl.law = lqr: every control instant is a time event; the sample is taken there (one
/// update per event) and F_C is held in between, as in Co-Simulation.
#[test]
fn control_instants_are_time_events() {
    let period = 0.02;
    let edit = |f: &Fmu| {
        f.set_int("ctrl.law", crane_model::control::Law::Lqr.code());
        f.set_real("ctrl.period", period);
    };
    let me = Fmu::me();
    me.setup_and_initialise(edit);
    let events = me.run_rk4(10.0, 0.005);
    assert_eq!(events.len(), 500, "one per period up to 10 s");
    for (k, t) in events.iter().enumerate() {
        assert!((t - (k + 1) as f64 * period).abs() < 1e-9, "{k}: {t}");
    }
    // The sample at t = 0 and one per event.
    assert_eq!(me.real("ctrl.updates"), 501.0);
    let fc = me.real("force.FC");
    let x = me.states();
    let (cs, cs_fmu) = cs_states(edit, 10.0, 0.01);
    assert_eq!(cs_fmu.real("ctrl.updates"), 501.0);
    let err = scaled_error(&x, &cs);
    eprintln!("ME RK4 vs CS with lqr: {err:e} of the nominals");
    assert!(err < 1e-8, "ME RK4 vs CS with lqr: {err:e} of the nominals");
    assert!((fc - cs_fmu.real("force.FC")).abs() < 1e-3 * fc.abs().max(1.0));
}

/// The bytes of the instance's FMU state: what "nothing changed" is checked against.
fn snapshot(f: &Fmu) -> Vec<u8> {
    let mut s: fmi2FMUstate = std::ptr::null_mut();
    let mut n = 0;
    // SAFETY: the instance's own calls with valid out-pointers.
    unsafe {
        f.ok(fmi2GetFMUstate::<Crane>(f.c, &mut s));
        f.ok(fmi2SerializedFMUstateSize::<Crane>(f.c, s, &mut n));
        let mut bytes = vec![0 as c_char; n];
        f.ok(fmi2SerializeFMUstate::<Crane>(
            f.c,
            s,
            bytes.as_mut_ptr(),
            n,
        ));
        f.ok(fmi2FreeFMUstate::<Crane>(f.c, &mut s));
        bytes.into_iter().map(|b| b as u8).collect()
    }
}

/// The ME functions.
const ME_FUNCTIONS: [&str; 10] = [
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
];

/// Calls the ME function `name` with valid arguments.
fn call_me(name: &str, c: fmi2Component) -> fmi2Status {
    let mut x = [0.0; NX];
    let p = x.as_mut_ptr();
    let mut info = fmi2EventInfo::default();
    let (mut e, mut t) = (0, 0);
    // SAFETY: valid arrays of the right lengths, live for the call.
    unsafe {
        match name {
            "fmi2EnterEventMode" => fmi2EnterEventMode::<Crane>(c),
            "fmi2NewDiscreteStates" => fmi2NewDiscreteStates::<Crane>(c, &mut info),
            "fmi2EnterContinuousTimeMode" => fmi2EnterContinuousTimeMode::<Crane>(c),
            "fmi2CompletedIntegratorStep" => {
                fmi2CompletedIntegratorStep::<Crane>(c, 1, &mut e, &mut t)
            }
            "fmi2SetTime" => fmi2SetTime::<Crane>(c, 0.0),
            "fmi2SetContinuousStates" => fmi2SetContinuousStates::<Crane>(c, p, NX),
            "fmi2GetDerivatives" => fmi2GetDerivatives::<Crane>(c, p, NX),
            "fmi2GetEventIndicators" => fmi2GetEventIndicators::<Crane>(c, p, 0),
            "fmi2GetContinuousStates" => fmi2GetContinuousStates::<Crane>(c, p, NX),
            "fmi2GetNominalsOfContinuousStates" => {
                fmi2GetNominalsOfContinuousStates::<Crane>(c, p, NX)
            }
            _ => unreachable!("{name}"),
        }
    }
}

/// Where each ME function may be called (FMI 2.0.4 §3.2.3), in the phases reached below.
fn allowed(function: &str, phase: &str) -> bool {
    let phases: &[&str] = match function {
        "fmi2EnterEventMode" | "fmi2SetTime" => &["event", "continuous"],
        "fmi2NewDiscreteStates" | "fmi2EnterContinuousTimeMode" => &["event"],
        "fmi2CompletedIntegratorStep" | "fmi2SetContinuousStates" => &["continuous"],
        "fmi2GetDerivatives" | "fmi2GetEventIndicators" | "fmi2GetContinuousStates" => {
            &["initialization", "event", "continuous", "terminated"]
        }
        "fmi2GetNominalsOfContinuousStates" => &[
            "instantiated",
            "initialization",
            "event",
            "continuous",
            "terminated",
        ],
        _ => unreachable!(),
    };
    phases.contains(&phase)
}

/// An ME instance brought to `phase`.
fn in_phase(phase: &str) -> Fmu {
    let f = Fmu::me();
    // SAFETY: the instance's own calls.
    unsafe {
        if phase == "instantiated" {
            return f;
        }
        f.ok(fmi2SetupExperiment::<Crane>(f.c, 0, 0.0, 0.0, 0, 0.0));
        f.ok(fmi2EnterInitializationMode::<Crane>(f.c));
        if phase == "initialization" {
            return f;
        }
        f.ok(fmi2ExitInitializationMode::<Crane>(f.c));
        if phase == "event" {
            return f;
        }
        let mut i = fmi2EventInfo::default();
        f.ok(fmi2NewDiscreteStates::<Crane>(f.c, &mut i));
        f.ok(fmi2EnterContinuousTimeMode::<Crane>(f.c));
        if phase == "continuous" {
            return f;
        }
        f.ok(fmi2Terminate::<Crane>(f.c));
        assert_eq!(phase, "terminated");
        f
    }
}

/// Every ME function in every phase it is not allowed in: fmi2Error, a log message naming the
/// function and the phase, and nothing changed (the serialized FMU state is the same bytes).
/// In the phases it is allowed in, with valid arguments, it succeeds.
#[test]
fn every_me_function_is_refused_in_every_wrong_phase() {
    let phases = [
        "instantiated",
        "initialization",
        "event",
        "continuous",
        "terminated",
    ];
    let mut refused = 0;
    for phase in phases {
        for name in ME_FUNCTIONS {
            let f = in_phase(phase);
            if allowed(name, phase) {
                let status = call_me(name, f.c);
                assert_eq!(status, fmi2OK, "{name} in {phase}: {}", f.last_log());
                continue;
            }
            let before = snapshot(&f);
            let n = f.log_len();
            assert_eq!(call_me(name, f.c), fmi2Error, "{name} in {phase}");
            assert!(f.log_len() > n, "{name} in {phase}: no message");
            let msg = f.last_log();
            assert!(
                msg.contains(name) && msg.contains("may not be called"),
                "{msg}"
            );
            assert_eq!(
                snapshot(&f),
                before,
                "{name} in {phase} changed the instance"
            );
            refused += 1;
        }
    }
    eprintln!("{refused} refusals");
    assert!(refused >= 25, "{refused}");
}

/// Null pointers and wrong lengths are refused with a message, and nothing changes; so are
/// non-finite times and states.
#[test]
fn null_pointers_wrong_lengths_and_non_finite_values_are_refused() {
    let f = in_phase("continuous");
    let before = snapshot(&f);
    let mut x = [0.0; NX + 1];
    let p = x.as_mut_ptr();
    // SAFETY: arrays of at least the lengths given, or null (which must be refused).
    let cases: Vec<(&str, fmi2Status)> = unsafe {
        vec![
            (
                "null",
                fmi2GetDerivatives::<Crane>(f.c, std::ptr::null_mut(), NX),
            ),
            (
                "null",
                fmi2GetContinuousStates::<Crane>(f.c, std::ptr::null_mut(), NX),
            ),
            (
                "null",
                fmi2SetContinuousStates::<Crane>(f.c, std::ptr::null(), NX),
            ),
            (
                "null",
                fmi2GetNominalsOfContinuousStates::<Crane>(f.c, std::ptr::null_mut(), NX),
            ),
            (
                "null",
                fmi2GetEventIndicators::<Crane>(f.c, std::ptr::null_mut(), 1),
            ),
            ("n = 9", fmi2GetDerivatives::<Crane>(f.c, p, NX + 1)),
            ("n = 7", fmi2GetContinuousStates::<Crane>(f.c, p, NX - 1)),
            ("n = 9", fmi2SetContinuousStates::<Crane>(f.c, p, NX + 1)),
            (
                "n = 0",
                fmi2GetNominalsOfContinuousStates::<Crane>(f.c, p, 0),
            ),
            ("n = 1", fmi2GetEventIndicators::<Crane>(f.c, p, 1)),
            ("not finite", fmi2SetTime::<Crane>(f.c, f64::NAN)),
            (
                "null",
                fmi2CompletedIntegratorStep::<Crane>(f.c, 1, std::ptr::null_mut(), &mut 0),
            ),
        ]
    };
    for (k, (what, status)) in cases.iter().enumerate() {
        assert_eq!(*status, fmi2Error, "case {k}");
        let log = f.log.lock().unwrap();
        let msg = &log[log.len() - cases.len() + k];
        assert!(msg.contains(what), "case {k}: {msg}");
    }
    let mut bad = [0.0; NX];
    bad[3] = f64::INFINITY;
    // SAFETY: nx values.
    let status = unsafe { fmi2SetContinuousStates::<Crane>(f.c, bad.as_ptr(), NX) };
    assert_eq!(status, fmi2Error);
    assert!(f.last_log().contains("cable.delta"), "{}", f.last_log());
    assert_eq!(snapshot(&f), before);
    // A null instance is refused too.
    // SAFETY: null is refused before anything is read.
    let status = unsafe { fmi2SetTime::<Crane>(std::ptr::null_mut(), 0.0) };
    assert_eq!(status, fmi2Error);
    // In event mode the event info pointer is checked.
    let e = in_phase("event");
    // SAFETY: null must be refused.
    let status = unsafe { fmi2NewDiscreteStates::<Crane>(e.c, std::ptr::null_mut()) };
    assert_eq!(status, fmi2Error);
    assert!(e.last_log().contains("null"), "{}", e.last_log());
}

/// A Co-Simulation function on an ME instance and an ME function on a Co-Simulation instance are
/// refused with a message naming the interface; tunable parameters wait for event mode; an FMU
/// state keeps its interface (a CS state is refused by an ME instance).
#[test]
fn interfaces_do_not_mix() {
    let me = in_phase("continuous");
    let mut t = 0.0;
    let mut s = fmi2OK;
    // SAFETY: valid out-pointers.
    unsafe {
        assert_eq!(fmi2DoStep::<Crane>(me.c, 0.0, 0.01, 1), fmi2Error);
        assert!(
            me.last_log().contains("CoSimulation function"),
            "{}",
            me.last_log()
        );
        assert_eq!(
            fmi2GetRealStatus::<Crane>(me.c, LAST_SUCCESSFUL_TIME, &mut t),
            fmi2Error
        );
        assert_eq!(
            fmi2GetStatus::<Crane>(me.c, DO_STEP_STATUS, &mut s),
            fmi2Error
        );
    }
    let cs = instantiate(FMI2_CO_SIMULATION).unwrap();
    cs.setup_and_initialise(|_| {});
    let mut x = [0.0; NX];
    // SAFETY: nx values.
    unsafe {
        assert_eq!(
            fmi2GetContinuousStates::<Crane>(cs.c, x.as_mut_ptr(), NX),
            fmi2Error
        );
        assert!(
            cs.last_log().contains("ModelExchange function"),
            "{}",
            cs.last_log()
        );
        assert_eq!(fmi2SetTime::<Crane>(cs.c, 1.0), fmi2Error);
        assert_eq!(fmi2EnterEventMode::<Crane>(cs.c), fmi2Error);
    }
    // Tunable parameter: refused in continuous-time mode, accepted in event mode.
    let tunable = vr("ctrl.kpA");
    let v = 123.0;
    // SAFETY: one vr and one value.
    let status = unsafe { fmi2SetReal::<Crane>(me.c, &tunable, 1, &v) };
    assert_eq!(status, fmi2Error);
    assert!(me.last_log().contains("event mode"), "{}", me.last_log());
    // An input is accepted in continuous-time mode and takes effect at once.
    let before = me.real("force.gust");
    me.set_real("in.Fgust", 50.0);
    assert_eq!(me.real("force.gust"), before + 50.0);
    // SAFETY: the instance's own call.
    me.ok(unsafe { fmi2EnterEventMode::<Crane>(me.c) });
    me.set_real("ctrl.kpA", v);
    assert_eq!(me.real("ctrl.kpA"), v);
    // A Co-Simulation FMU state is refused by a Model Exchange instance.
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    let mut n = 0;
    // SAFETY: the instances' own calls with valid out-pointers.
    unsafe {
        cs.ok(fmi2GetFMUstate::<Crane>(cs.c, &mut state));
        cs.ok(fmi2SerializedFMUstateSize::<Crane>(cs.c, state, &mut n));
        let mut bytes = vec![0 as c_char; n];
        cs.ok(fmi2SerializeFMUstate::<Crane>(
            cs.c,
            state,
            bytes.as_mut_ptr(),
            n,
        ));
        let mut into: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate::<Crane>(me.c, bytes.as_ptr(), n, &mut into),
            fmi2Error
        );
        assert!(me.last_log().contains("CoSimulation"), "{}", me.last_log());
    }
}

/// An FMU state taken in continuous-time mode restores the phase, time, states and the held
/// event; a serialized one too, into another ME instance.
#[test]
fn fmu_states_work_in_model_exchange() {
    let f = Fmu::me();
    f.setup_and_initialise(|f| f.set_real("hoist.target", 20.0));
    let events = f.run_rk4(2.0, 0.01);
    assert!(!events.is_empty());
    let bytes = snapshot(&f);
    let x = f.states();
    let dx = f.derivatives();
    let g = Fmu::me();
    let mut s: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: the instance's own calls with valid pointers.
    unsafe {
        g.ok(fmi2DeSerializeFMUstate::<Crane>(
            g.c,
            bytes.as_ptr() as *const c_char,
            bytes.len(),
            &mut s,
        ));
        g.ok(fmi2SetFMUstate::<Crane>(g.c, s));
    }
    // In continuous-time mode again: the states and derivatives are the same bits.
    assert_eq!(g.states(), x);
    assert_eq!(g.derivatives(), dx);
    let mut ci = (0, 0);
    // SAFETY: two booleans.
    g.ok(unsafe { fmi2CompletedIntegratorStep::<Crane>(g.c, 1, &mut ci.0, &mut ci.1) });
    assert_eq!(snapshot(&g), bytes);
}

/// The description declares Model Exchange next to Co-Simulation, the eight states' derivatives
/// and their dependencies.
#[test]
fn the_description_declares_model_exchange() {
    let md = fmi2::description::model_description::<Crane>().unwrap();
    let me = md.model_exchange.as_ref().expect("<ModelExchange>");
    assert_eq!(me.model_identifier, "CraneAirship");
    assert_eq!(me.provides_directional_derivative, Some(true));
    assert_eq!(md.number_of_event_indicators, Some(0));
    let vars = &md.model_variables.variables;
    let index = |n: &str| vars.iter().position(|v| v.name == n).unwrap() as u32 + 1;
    let der = |n: &str| match &vars[index(n) as usize - 1].kind {
        model_description::VariableKind::Real(r) => r.derivative,
        _ => None,
    };
    assert_eq!(der("airship.v"), Some(index("airship.x")));
    assert_eq!(der("cable.alpha"), Some(index("cable.omega")));
    assert_eq!(der("cable.deltaDdot"), Some(index("cable.deltaDot")));
    assert_eq!(der("airship.x"), None);
    let d = &md.model_structure.derivatives.as_ref().unwrap().unknowns;
    assert_eq!(d.len(), 8);
    assert_eq!(d[0].index, index("airship.v"));
    assert_eq!(d[0].dependencies, Some(vec![index("airship.v")]));
    assert_eq!(d[4].index, index("airship.a"));
    let deps = d[4].dependencies.as_ref().unwrap();
    assert_eq!(deps.len(), 12, "8 states and 4 inputs");
    assert!(deps.contains(&index("in.FA")) && deps.contains(&index("cable.delta")));
    // fmi2GetDirectionalDerivative checks its value references' roles, then the model
    // computes (what it cannot differentiate it refuses with the reason).
    let f = in_phase("continuous");
    let (u, k) = (vr("airship.a"), vr("airship.x"));
    let (seed, mut out) = (1.0, 0.0);
    // SAFETY: one of each.
    unsafe {
        f.ok(fmi2GetDirectionalDerivative::<Crane>(
            f.c, &u, 1, &k, 1, &seed, &mut out,
        ));
        assert!(out.is_finite() && out != 0.0, "∂ẍ_A/∂x_A = {out}");
        let w = vr("winch[1].tension");
        assert_eq!(
            fmi2GetDirectionalDerivative::<Crane>(f.c, &w, 1, &k, 1, &seed, &mut out),
            fmi2Error
        );
        assert!(
            f.last_log().contains("tension distribution"),
            "{}",
            f.last_log()
        );
        let p = vr("ctrl.kpA");
        assert_eq!(
            fmi2GetDirectionalDerivative::<Crane>(f.c, &u, 1, &p, 1, &seed, &mut out),
            fmi2Error
        );
        assert!(
            f.last_log().contains("not an input or a continuous state"),
            "{}",
            f.last_log()
        );
        assert_eq!(
            fmi2GetDirectionalDerivative::<Crane>(f.c, &p, 1, &k, 1, &seed, &mut out),
            fmi2Error
        );
        assert!(f.last_log().contains("not an output"), "{}", f.last_log());
    }
}

/// The GUID covers what Model Exchange declares, so it changed with it; a Co-Simulation state of
/// the release before (payload layout 4, its GUID then the table's alone) still loads and
/// continues bit for bit as the run it was taken from.
#[test]
fn a_state_of_the_release_before_model_exchange_still_loads() {
    const BEFORE: &str = "{dd127fa1-a3ef-d671-5073-72b9b4904e66}";
    assert_ne!(model_guid::<Crane>(), BEFORE);
    assert!(Crane::EARLIER_STATES.contains(&BEFORE));
    let steps = |f: &Fmu, from: usize, to: usize| {
        for k in from..to {
            // SAFETY: the instance's own call.
            f.ok(unsafe { fmi2DoStep::<Crane>(f.c, k as f64 * 0.01, 0.01, FMI2_TRUE) });
        }
    };
    let a = instantiate(FMI2_CO_SIMULATION).unwrap();
    a.setup_and_initialise(|_| {});
    steps(&a, 0, 300);
    let bytes = snapshot(&a);
    // Re-frame this state as that release wrote it: layout 4 is layout 6 without the parameter
    // rows from `motion` on, the spatial section at the end (3 inputs and a flag) and the held
    // event before it (2 flags and 2 times), under the old GUID.
    let guid = model_guid::<Crane>();
    let origin = |guid: &'static str, layout| fmi2::state::Origin {
        magic: &Crane::STATE_MAGIC,
        model: Crane::MODEL_NAME,
        guid,
        layout,
        earlier: Crane::EARLIER_STATES,
    };
    let ours: &'static str = Box::leak(guid.into_boxed_str());
    let frame = fmi2::state::decode(origin(ours, Crane::STATE_LAYOUT), &bytes).unwrap();
    let rows = crane_model::PARAMS;
    let first = rows.iter().position(|r| r.name == "motion").unwrap();
    let n = frame.payload.len();
    let payload = [
        &frame.payload[..8 * first],
        &frame.payload[8 * rows.len()..n - (3 * 8 + 1) - 18],
    ]
    .concat();
    let old = fmi2::state::encode(origin(BEFORE, 4), frame.phase, &payload);
    let b = instantiate(FMI2_CO_SIMULATION).unwrap();
    let mut s: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: the instance's own calls with valid pointers.
    unsafe {
        b.ok(fmi2DeSerializeFMUstate::<Crane>(
            b.c,
            old.as_ptr() as *const c_char,
            old.len(),
            &mut s,
        ));
        b.ok(fmi2SetFMUstate::<Crane>(b.c, s));
    }
    steps(&a, 300, 400);
    steps(&b, 300, 400);
    for name in [
        "airship.x",
        "cable.theta",
        "cable.deltaDot",
        "stats.thetaPeak",
    ] {
        assert_eq!(a.real(name).to_bits(), b.real(name).to_bits(), "{name}");
    }
}

/// ∂(derivatives)/∂(states) through fmi2GetDirectionalDerivative, column by column.
fn jacobian_through_the_abi(g: &Fmu) -> [[f64; NX]; NX] {
    let states = Crane::STATES;
    let unknowns: Vec<u32> = states.iter().map(|s| vr(s.derivative)).collect();
    let knowns: Vec<u32> = states.iter().map(|s| vr(s.name)).collect();
    let mut a = [[0.0; NX]; NX];
    for j in 0..NX {
        let mut seed = [0.0; NX];
        seed[j] = 1.0;
        let mut col = [f64::NAN; NX];
        // SAFETY: NX value references, seeds and results.
        g.ok(unsafe {
            fmi2GetDirectionalDerivative::<Crane>(
                g.c,
                unknowns.as_ptr(),
                NX,
                knowns.as_ptr(),
                NX,
                seed.as_ptr(),
                col.as_mut_ptr(),
            )
        });
        for i in 0..NX {
            a[i][j] = col[i];
        }
    }
    a
}

/// The Jacobian a Model Exchange master gets at the origin (no gust) is the model's
/// linearisation (docs/model-equations.md §6, which the model's tests hold to the closed form),
/// to 1e-12 of its largest entry, for the three variants.
#[test]
fn the_directional_derivatives_at_the_origin_are_the_linearisation() {
    for variant in ["reduced", "full", "reduced_consistent"] {
        let g = Fmu::me();
        let code = crane_model::Variant::ALL
            .iter()
            .find(|v| v.name() == variant)
            .unwrap()
            .code();
        g.setup_and_initialise(|g| {
            g.set_real("gust.A", 0.0);
            g.set_int("model", code);
        });
        g.new_discrete_states();
        // SAFETY: the instance's own call.
        g.ok(unsafe { fmi2EnterContinuousTimeMode::<Crane>(g.c) });
        let a = jacobian_through_the_abi(&g);
        let mut p = crane_model::Params::default();
        p.gust.amplitude = 0.0;
        p.variant = *crane_model::Variant::ALL
            .iter()
            .find(|v| v.name() == variant)
            .unwrap();
        let exact =
            crane_model::linear::linearisation(&crane_model::Model::new(p).unwrap()).unwrap();
        let scale = exact.abs().max();
        for i in 0..NX {
            for j in 0..NX {
                assert!(
                    (a[i][j] - exact[(i, j)]).abs() <= 1e-12 * scale,
                    "{variant} A[{i},{j}] {} vs {}",
                    a[i][j],
                    exact[(i, j)]
                );
            }
        }
    }
}

/// While hoisting, between events, the derivatives use the drive's piece held since the last
/// event; so do their directional derivatives: central differences of fmi2GetDerivatives along
/// each state agree to 1e-7 of the column's scale, past a switch of the drive the master has not
/// yet stopped at.
#[test]
fn directional_derivatives_use_the_held_piece_while_hoisting() {
    let g = Fmu::me();
    g.setup_and_initialise(|g| {
        g.set_bool("hoist.internal", true);
        g.set_real("hoist.target", 22.0);
    });
    let next = Fmu::next_event(&g.new_discrete_states()).expect("the drive's first switch");
    // SAFETY: the instance's own call.
    g.ok(unsafe { fmi2EnterContinuousTimeMode::<Crane>(g.c) });
    // Past the switch: the held piece is the acceleration ramp, not the piece in force there.
    let t = next + 0.5;
    let x0 = [0.3, -0.1, 0.02, 1e-5, 0.1, -0.05, 0.01, 1e-5];
    g.set_time(t);
    g.set_states(&x0);
    let a = jacobian_through_the_abi(&g);
    let nominals = crane_fmu::NOMINALS;
    for j in 0..NX {
        let h = 1e-4 * nominals[j];
        let (mut xp, mut xm) = (x0, x0);
        xp[j] += h;
        xm[j] -= h;
        let (fp, fm) = (g.f(t, &xp), g.f(t, &xm));
        let scale = (0..NX).map(|i| a[i][j].abs()).fold(1e-300, f64::max);
        for i in 0..NX {
            let num = (fp[i] - fm[i]) / (2.0 * h);
            assert!(
                (a[i][j] - num).abs() <= 1e-7 * scale,
                "A[{i},{j}] {} vs central {num}",
                a[i][j]
            );
        }
    }
}

/// Model Exchange integrates the planar states: with motion = spatial every call that needs them
/// is fmi2Error with a message naming what 3-D supports, and the instance stays usable.
#[test]
fn model_exchange_is_refused_with_motion_spatial() {
    let f = Fmu::me();
    f.setup_and_initialise(|f| {
        f.set_int("motion", 2);
        f.set_int("model", 2);
    });
    let mut x = [0.0; NX];
    // SAFETY: nx values.
    let status = unsafe { fmi2GetContinuousStates::<Crane>(f.c, x.as_mut_ptr(), NX) };
    assert_eq!(status, fmi2Error);
    let log = f.last_log();
    assert!(
        log.contains("motion = spatial") && log.contains("Co-Simulation"),
        "{log}"
    );
    // The outputs exist (the spatial simulation computes them).
    assert!(f.real("airship.y").is_finite());
}
