//! The layer through its C functions: on a small test model of this file (scalars, an array,
//! an enumeration, a step that fails, a step that panics) and on the fmi2 layer's oscillator.

use std::ffi::CString;
use std::path::PathBuf;
use std::ptr::{null, null_mut};
use std::sync::{Mutex, OnceLock};

use fmi2::state::ByteWriter;
use fmi2::{ByteReader, EnumerationType, FmuModel, StepError, Value, Variable};
use model_description::{Causality, DefaultExperiment, Initial, Variability};

use crate::functions::*;
use crate::instance::{instantiation_token, Phase};
use crate::layout::{Kind, Layout};
use crate::types::*;
use crate::Fmi3Model;

use fmi3Status::*;

/// y[i] relaxes towards i·u at rate k; `mode` scales the rate; `fail` makes the next step an
/// error, `panic` makes it panic.
#[derive(Clone, Debug, Default)]
struct Relax {
    k: f64,
    u: f64,
    y: [f64; 3],
    t: f64,
    n: i32,
    mode: i32,
    fail: bool,
    panic: bool,
}

fn table() -> &'static [Variable<Relax>] {
    static T: OnceLock<Vec<Variable<Relax>>> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = vec![
            Variable {
                name: "k",
                value_reference: 1,
                description: "rate",
                causality: Causality::Parameter,
                variability: Variability::Fixed,
                initial: Some(Initial::Exact),
                depends_on: &[],
                value: Value::Real {
                    unit: "1/s",
                    min: Some(0.0),
                    max: None,
                    get: Box::new(|m: &Relax| m.k),
                    set: Some(Box::new(|m: &mut Relax, v| {
                        if v >= 0.0 {
                            m.k = v;
                            Ok(())
                        } else {
                            Err("k must be >= 0".into())
                        }
                    })),
                },
            },
            Variable {
                name: "u",
                value_reference: 2,
                description: "target",
                causality: Causality::Input,
                variability: Variability::Continuous,
                initial: None,
                depends_on: &[],
                value: Value::Real {
                    unit: "m",
                    min: None,
                    max: None,
                    get: Box::new(|m: &Relax| m.u),
                    set: Some(Box::new(|m: &mut Relax, v| {
                        m.u = v;
                        Ok(())
                    })),
                },
            },
        ];
        const NAMES: [&str; 3] = ["y[1]", "y[2]", "y[3]"];
        for (i, name) in NAMES.into_iter().enumerate() {
            t.push(Variable {
                name,
                value_reference: 3 + i as u32,
                description: "relaxed value",
                causality: Causality::Output,
                variability: Variability::Continuous,
                initial: Some(Initial::Calculated),
                depends_on: &[],
                value: Value::Real {
                    unit: "m",
                    min: None,
                    max: None,
                    get: Box::new(move |m: &Relax| m.y[i]),
                    set: None,
                },
            });
        }
        t.push(Variable {
            name: "n",
            value_reference: 6,
            description: "an integer",
            causality: Causality::Parameter,
            variability: Variability::Tunable,
            initial: Some(Initial::Exact),
            depends_on: &[],
            value: Value::Integer {
                min: None,
                max: None,
                get: Box::new(|m: &Relax| m.n),
                set: Some(Box::new(|m: &mut Relax, v| {
                    m.n = v;
                    Ok(())
                })),
            },
        });
        let boolean = |name, vr, get: fn(&Relax) -> bool, set: fn(&mut Relax, bool)| Variable {
            name,
            value_reference: vr,
            description: "test hook",
            causality: Causality::Parameter,
            variability: Variability::Tunable,
            initial: Some(Initial::Exact),
            depends_on: &[],
            value: Value::Boolean {
                get: Box::new(get),
                set: Some(Box::new(move |m: &mut Relax, v| {
                    set(m, v);
                    Ok(())
                })),
            },
        };
        t.push(boolean("fail", 7, |m| m.fail, |m, v| m.fail = v));
        t.push(Variable {
            name: "mode",
            value_reference: 8,
            description: "rate scale",
            causality: Causality::Parameter,
            variability: Variability::Tunable,
            initial: Some(Initial::Exact),
            depends_on: &[],
            value: Value::Enumeration {
                type_name: "Mode",
                get: Box::new(|m: &Relax| m.mode),
                set: Some(Box::new(|m: &mut Relax, v| {
                    if (1..=2).contains(&v) {
                        m.mode = v;
                        Ok(())
                    } else {
                        Err(format!("{v} is not a Mode"))
                    }
                })),
            },
        });
        t.push(boolean("panic", 9, |m| m.panic, |m, v| m.panic = v));
        t
    })
}

impl FmuModel for Relax {
    const MODEL_NAME: &'static str = "Relax";
    const STATE_MAGIC: [u8; 8] = *b"RELAXFMU";
    const VERSION: &'static str = "1";
    const DESCRIPTION: &'static str = "test model";
    const AUTHOR: &'static str = "test";
    const LICENSE: &'static str = "MIT";
    fn table() -> &'static [Variable<Self>] {
        table()
    }
    fn enumerations() -> &'static [EnumerationType] {
        &[(
            "Mode",
            "rate scale",
            &[("slow", 1, "rate k"), ("fast", 2, "rate 2k")],
        )]
    }
    fn default_experiment() -> DefaultExperiment {
        DefaultExperiment {
            start_time: Some(0.0),
            stop_time: Some(1.0),
            tolerance: None,
            step_size: Some(0.1),
        }
    }
    fn instantiate(_: Option<PathBuf>) -> Result<Self, String> {
        Ok(Relax {
            k: 1.0,
            mode: 1,
            ..Relax::default()
        })
    }
    fn setup_experiment(&mut self, t: f64, _: Option<f64>) -> Result<Option<String>, String> {
        self.t = t;
        Ok(None)
    }
    fn exit_initialization(&mut self) -> Result<(), String> {
        Ok(())
    }
    fn prepare_outputs(&mut self, _: &str) -> Result<(), String> {
        Ok(())
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn do_step(&mut self, h: f64) -> Result<(), StepError> {
        if self.panic {
            panic!("deliberate panic");
        }
        if self.fail {
            return Err(StepError::Error("deliberate failure".into()));
        }
        if h > 1.0 {
            return Err(StepError::Discard("steps above 1 s are discarded".into()));
        }
        let rate = self.k * f64::from(self.mode);
        for (i, y) in self.y.iter_mut().enumerate() {
            let target = (i + 1) as f64 * self.u;
            *y = target + (*y - target) * (-rate * h).exp();
        }
        self.t += h;
        Ok(())
    }
    fn save(&self, out: &mut Vec<u8>) {
        for v in [self.k, self.u, self.y[0], self.y[1], self.y[2], self.t] {
            out.put_f64(v);
        }
        out.put_u64(self.n as u64);
        out.put_u64(self.mode as u64);
        out.put_u8(self.fail as u8);
    }
    fn load(&mut self, _: u32, r: &mut ByteReader) -> Result<(), String> {
        self.k = r.f64()?;
        self.u = r.f64()?;
        for y in &mut self.y {
            *y = r.f64()?;
        }
        self.t = r.f64()?;
        self.n = r.u64()? as i32;
        self.mode = r.u64()? as i32;
        self.fail = r.u8()? != 0;
        self.panic = false;
        Ok(())
    }

    const PROVIDES_DIRECTIONAL_DERIVATIVE: bool = true;

    /// The steady state's gains, by the table's value references: ∂y[i]/∂u = i (y[i] has VR
    /// 2 + i, u VR 2), every other derivative 0.
    fn directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        out: &mut [f64],
    ) -> Result<(), String> {
        for (o, u) in out.iter_mut().zip(unknowns) {
            *o = knowns
                .iter()
                .zip(seed)
                .map(|(k, x)| match (*u, *k) {
                    (3..=5, 2) => f64::from(u - 2) * x,
                    _ => 0.0,
                })
                .sum();
        }
        Ok(())
    }
}

impl Fmi3Model for Relax {
    fn time_value_reference() -> u32 {
        0
    }
}

impl Fmi3Model for oscillator::Oscillator {
    fn time_value_reference() -> u32 {
        0
    }
}

/// The messages the logger received (tests run in parallel: each test filters by its own
/// instance name).
static LOG: Mutex<Vec<(fmi3Status, String)>> = Mutex::new(Vec::new());

unsafe extern "C" fn logger(
    _env: fmi3InstanceEnvironment,
    status: fmi3Status,
    _category: fmi3String,
    message: fmi3String,
) {
    // SAFETY: the layer passes a NUL-terminated message.
    let text = unsafe { std::ffi::CStr::from_ptr(message) }
        .to_string_lossy()
        .into_owned();
    LOG.lock().unwrap().push((status, text));
}

fn messages(name: &str) -> Vec<String> {
    let prefix = format!("{name}: ");
    LOG.lock()
        .unwrap()
        .iter()
        .filter(|(_, m)| m.starts_with(&prefix))
        .map(|(_, m)| m.clone())
        .collect()
}

fn instantiate<M: Fmi3Model>(name: &str, early_return: bool) -> fmi3Instance {
    let name = CString::new(name).unwrap();
    let token = CString::new(instantiation_token::<M>()).unwrap();
    // SAFETY: valid strings and callback.
    unsafe {
        fmi3InstantiateCoSimulation::<M>(
            name.as_ptr(),
            token.as_ptr(),
            c"/nonexistent/resources/".as_ptr(),
            FMI3_FALSE,
            FMI3_TRUE,
            FMI3_FALSE,
            u8::from(early_return),
            null(),
            0,
            null_mut(),
            Some(logger),
            None,
        )
    }
}

fn phase<M: Fmi3Model>(c: fmi3Instance) -> Phase {
    crate::functions::with_instance::<M, _>(c, |i| i.phase()).expect("a live instance")
}

fn init<M: Fmi3Model>(c: fmi3Instance) {
    // SAFETY: a live instance.
    unsafe {
        assert_eq!(
            fmi3EnterInitializationMode::<M>(c, FMI3_FALSE, 0.0, 0.0, FMI3_FALSE, 0.0),
            fmi3OK
        );
        assert_eq!(fmi3ExitInitializationMode::<M>(c), fmi3OK);
    }
}

struct Step {
    status: fmi3Status,
    early: u8,
    last: f64,
}

fn step<M: Fmi3Model>(c: fmi3Instance, t: f64, h: f64) -> Step {
    let (mut event, mut terminate, mut early, mut last) = (7u8, 7u8, 7u8, f64::NAN);
    // SAFETY: a live instance and valid out pointers.
    let status = unsafe {
        fmi3DoStep::<M>(
            c,
            t,
            h,
            FMI3_TRUE,
            &mut event,
            &mut terminate,
            &mut early,
            &mut last,
        )
    };
    if status == fmi3OK {
        assert_eq!((event, terminate), (FMI3_FALSE, FMI3_FALSE));
    }
    Step {
        status,
        early,
        last,
    }
}

fn get_f64<M: Fmi3Model>(c: fmi3Instance, vrs: &[u32], n: usize) -> (fmi3Status, Vec<f64>) {
    let mut out = vec![f64::NAN; n];
    // SAFETY: valid arrays of the lengths given.
    let s = unsafe { fmi3GetFloat64::<M>(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr(), n) };
    (s, out)
}

fn set_f64<M: Fmi3Model>(c: fmi3Instance, vrs: &[u32], v: &[f64]) -> fmi3Status {
    // SAFETY: valid arrays of the lengths given.
    unsafe { fmi3SetFloat64::<M>(c, vrs.as_ptr(), vrs.len(), v.as_ptr(), v.len()) }
}

fn free<M: Fmi3Model>(c: fmi3Instance) {
    // SAFETY: a live instance, freed once.
    unsafe { fmi3FreeInstance::<M>(c) };
}

#[test]
fn layout_gathers_indexed_scalars_into_arrays() {
    let l = Layout::of::<Relax>().unwrap();
    let names: Vec<&str> = l.entries.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["time", "k", "u", "y", "n", "fail", "mode", "panic"]);
    let y = l.get(3).unwrap();
    assert_eq!((y.kind.clone(), y.len()), (Kind::Array(vec![2, 3, 4]), 3));
    assert!(l.get(4).is_none() && l.get(5).is_none());
    assert_eq!(l.get(0).unwrap().kind, Kind::Time);
    // A VR used twice (FMI 3 wants them unique across types) is refused.
    assert!(Layout::new(Relax::table(), 8)
        .unwrap_err()
        .contains("unique"));
}

#[test]
fn description_is_fmi3() {
    let xml = crate::description::model_description_xml::<Relax>().unwrap();
    for s in [
        r#"fmiVersion="3.0""#,
        r#"<Float64 name="time" valueReference="0""#,
        r#"causality="independent""#,
        r#"<Float64 name="y" valueReference="3""#,
        r#"<Dimension start="3"/>"#,
        r#"<Enumeration name="mode" valueReference="8""#,
        r#"declaredType="Mode""#,
        r#"<Int32 name="n""#,
        r#"<Boolean name="fail" valueReference="7""#,
        r#"start="false""#,
        r#"<Output valueReference="3" dependencies=""/>"#,
        r#"<InitialUnknown valueReference="3" dependencies="1 6 7 8 9""#,
        r#"<EnumerationType name="Mode""#,
        r#"hasEventMode="false""#,
    ] {
        assert!(xml.contains(s), "{s} missing in\n{xml}");
    }
    assert_ne!(
        instantiation_token::<Relax>(),
        fmi2::description::model_guid::<Relax>()
    );
}

#[test]
fn instantiation_checks_token_and_interface() {
    let name = c"inst";
    // SAFETY: valid strings; the functions must refuse.
    unsafe {
        let bad = fmi3InstantiateCoSimulation::<Relax>(
            name.as_ptr(),
            c"{wrong}".as_ptr(),
            null(),
            0,
            0,
            0,
            0,
            null(),
            0,
            null_mut(),
            Some(logger),
            None,
        );
        assert!(bad.is_null());
        let token = CString::new(instantiation_token::<Relax>()).unwrap();
        let event_mode = fmi3InstantiateCoSimulation::<Relax>(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            0,
            1,
            0,
            null(),
            0,
            null_mut(),
            Some(logger),
            None,
        );
        assert!(event_mode.is_null());
        let me = fmi3InstantiateModelExchange::<Relax>(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            0,
            null_mut(),
            Some(logger),
        );
        assert!(me.is_null());
        let se = fmi3InstantiateScheduledExecution::<Relax>(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            0,
            null_mut(),
            Some(logger),
            None,
            None,
            None,
        );
        assert!(se.is_null());
        assert!(fmi3InstantiateCoSimulation::<Relax>(
            null(),
            token.as_ptr(),
            null(),
            0,
            0,
            0,
            0,
            null(),
            0,
            null_mut(),
            None,
            None,
        )
        .is_null());
        assert_eq!(
            std::ffi::CStr::from_ptr(fmi3GetVersion::<Relax>()).to_str(),
            Ok("3.0")
        );
    }
}

/// Every function in every state it is not allowed in is refused with fmi3Error and a message,
/// and changes nothing: neither the state nor the model.
#[test]
fn wrong_state_calls_are_refused_and_change_nothing() {
    use crate::instance::allowed as a;
    let masks: [(&str, u32); 15] = [
        ("fmi3SetDebugLogging", a::SET_DEBUG_LOGGING),
        ("fmi3EnterInitializationMode", a::ENTER_INITIALIZATION),
        ("fmi3ExitInitializationMode", a::EXIT_INITIALIZATION),
        ("fmi3GetFloat64", a::GET),
        ("fmi3SetFloat64", a::SET),
        ("fmi3GetInt32", a::GET),
        ("fmi3SetInt32", a::SET),
        ("fmi3GetInt64", a::GET),
        ("fmi3GetBoolean", a::GET),
        ("fmi3SetBoolean", a::SET),
        ("fmi3GetFMUState", a::FMU_STATE),
        ("fmi3SerializedFMUStateSize", a::FMU_STATE),
        ("fmi3FreeFMUState", a::FMU_STATE),
        ("fmi3DoStep", a::DO_STEP),
        ("fmi3Terminate", a::TERMINATE),
    ];
    let phases = [
        Phase::Instantiated,
        Phase::InitializationMode,
        Phase::StepMode,
        Phase::StepDiscarded,
        Phase::Terminated,
        Phase::Error,
        Phase::Fatal,
    ];
    for (k, target) in phases.into_iter().enumerate() {
        for (function, mask) in masks {
            if mask & (1 << target as u32) != 0 {
                continue;
            }
            let name = format!("wrong-state-{k}-{function}");
            let c = instantiate::<Relax>(&name, false);
            // SAFETY: a live instance.
            unsafe {
                match target {
                    Phase::Instantiated => {}
                    Phase::InitializationMode => {
                        fmi3EnterInitializationMode::<Relax>(c, 0, 0.0, 0.0, 0, 0.0);
                    }
                    _ => {
                        init::<Relax>(c);
                        step::<Relax>(c, 0.0, 0.1);
                        match target {
                            Phase::Terminated => {
                                fmi3Terminate::<Relax>(c);
                            }
                            Phase::StepDiscarded => {
                                step::<Relax>(c, 0.1, 2.0);
                            }
                            Phase::Error => {
                                fmi3SetBoolean::<Relax>(c, [7].as_ptr(), 1, [1].as_ptr(), 1);
                                step::<Relax>(c, 0.1, 0.1);
                            }
                            Phase::Fatal => {
                                fmi3SetBoolean::<Relax>(c, [9].as_ptr(), 1, [1].as_ptr(), 1);
                                step::<Relax>(c, 0.1, 0.1);
                            }
                            _ => {}
                        }
                    }
                }
            }
            let before = crate::functions::with_instance::<Relax, _>(c, |i| i.time()).unwrap();
            let status = call_one(c, function);
            assert_eq!(status, fmi3Error, "{function} in {target:?}");
            assert_eq!(phase::<Relax>(c), target, "{function} changed the state");
            let after = crate::functions::with_instance::<Relax, _>(c, |i| i.time()).unwrap();
            assert_eq!(before.to_bits(), after.to_bits());
            let log = messages(&name);
            assert!(
                log.iter()
                    .any(|m| m.contains(function) && m.contains("may not be called in state")),
                "{function} in {target:?}: {log:?}"
            );
            free::<Relax>(c);
        }
    }
}

/// The one call `function` of [`call_each`], alone.
fn call_one(c: fmi3Instance, function: &str) -> fmi3Status {
    type R = Relax;
    let mut f = [0.0f64; 4];
    let mut i32s = [0i32; 4];
    let mut i64s = [0i64; 4];
    let mut b = [0u8; 4];
    let mut sz = 0usize;
    let mut st: fmi3FMUState = null_mut();
    let (mut e1, mut e2, mut e3, mut last) = (0u8, 0u8, 0u8, 0.0);
    // SAFETY: valid arguments for every call.
    unsafe {
        match function {
            "fmi3SetDebugLogging" => fmi3SetDebugLogging::<R>(c, 1, 0, null()),
            "fmi3EnterInitializationMode" => {
                fmi3EnterInitializationMode::<R>(c, 0, 0.0, 0.0, 0, 0.0)
            }
            "fmi3ExitInitializationMode" => fmi3ExitInitializationMode::<R>(c),
            "fmi3GetFloat64" => fmi3GetFloat64::<R>(c, [1].as_ptr(), 1, f.as_mut_ptr(), 1),
            "fmi3SetFloat64" => fmi3SetFloat64::<R>(c, [2].as_ptr(), 1, f.as_ptr(), 1),
            "fmi3GetInt32" => fmi3GetInt32::<R>(c, [6].as_ptr(), 1, i32s.as_mut_ptr(), 1),
            "fmi3SetInt32" => fmi3SetInt32::<R>(c, [6].as_ptr(), 1, i32s.as_ptr(), 1),
            "fmi3GetInt64" => fmi3GetInt64::<R>(c, [8].as_ptr(), 1, i64s.as_mut_ptr(), 1),
            "fmi3GetBoolean" => fmi3GetBoolean::<R>(c, [7].as_ptr(), 1, b.as_mut_ptr(), 1),
            "fmi3SetBoolean" => fmi3SetBoolean::<R>(c, [7].as_ptr(), 1, b.as_ptr(), 1),
            "fmi3GetFMUState" => fmi3GetFMUState::<R>(c, &mut st),
            "fmi3SerializedFMUStateSize" => fmi3SerializedFMUStateSize::<R>(c, st, &mut sz),
            "fmi3FreeFMUState" => fmi3FreeFMUState::<R>(c, &mut st),
            "fmi3DoStep" => fmi3DoStep::<R>(c, 0.1, 0.1, 1, &mut e1, &mut e2, &mut e3, &mut last),
            "fmi3Terminate" => fmi3Terminate::<R>(c),
            other => panic!("no call {other}"),
        }
    }
}

#[test]
fn null_and_foreign_pointers_are_refused() {
    let c = instantiate::<Relax>("nulls", false);
    init::<Relax>(c);
    let mut out = [0.0f64; 2];
    let mut word = [0u64; 2];
    // SAFETY: null, foreign and misaligned pointers, which the layer must refuse.
    unsafe {
        assert_eq!(fmi3Terminate::<Relax>(null_mut()), fmi3Error);
        let mut junk = [0u64; 8];
        assert_eq!(fmi3Terminate::<Relax>(junk.as_mut_ptr().cast()), fmi3Error);
        assert_eq!(
            fmi3GetFloat64::<Relax>(c, null(), 1, out.as_mut_ptr(), 1),
            fmi3Error
        );
        assert_eq!(
            fmi3GetFloat64::<Relax>(c, [1].as_ptr(), 1, null_mut(), 1),
            fmi3Error
        );
        let misaligned = (word.as_mut_ptr() as *mut u8).add(1) as *mut f64;
        assert_eq!(
            fmi3GetFloat64::<Relax>(c, [1].as_ptr(), 1, misaligned, 1),
            fmi3Error
        );
        // n = 0 needs no arrays.
        assert_eq!(fmi3GetFloat64::<Relax>(c, null(), 0, null_mut(), 0), fmi3OK);
        let (mut a, mut b, mut d) = (0u8, 0u8, 0u8);
        assert_eq!(
            fmi3DoStep::<Relax>(c, 0.0, 0.1, 1, &mut a, &mut b, &mut d, null_mut()),
            fmi3Error
        );
        assert_eq!(phase::<Relax>(c), Phase::StepMode);
        assert_eq!(get_f64::<Relax>(c, &[0], 1).1, [0.0], "no step was taken");
        assert_eq!(fmi3SetFMUState::<Relax>(c, null_mut()), fmi3Error);
        assert_eq!(
            fmi3SetFMUState::<Relax>(c, junk.as_mut_ptr().cast()),
            fmi3Error
        );
        assert_eq!(fmi3GetFMUState::<Relax>(c, null_mut()), fmi3Error);
        // The wrong count of values, an unknown VR, a VR of another type.
        assert_eq!(get_f64::<Relax>(c, &[3], 2).0, fmi3Error);
        assert_eq!(get_f64::<Relax>(c, &[99], 1).0, fmi3Error);
        assert_eq!(get_f64::<Relax>(c, &[6], 1).0, fmi3Error);
        // Types the table does not have: nothing is fine, any VR refused.
        let mut bytes = [0u8; 1];
        assert_eq!(fmi3GetUInt8::<Relax>(c, null(), 0, null_mut(), 0), fmi3OK);
        assert_eq!(
            fmi3GetUInt8::<Relax>(c, [1].as_ptr(), 1, bytes.as_mut_ptr(), 1),
            fmi3Error
        );
        assert_eq!(
            fmi3GetClock::<Relax>(c, [1].as_ptr(), 1, bytes.as_mut_ptr()),
            fmi3Error
        );
        assert_eq!(
            fmi3GetAdjointDerivative::<Relax>(
                c,
                [3].as_ptr(),
                1,
                [2].as_ptr(),
                1,
                [1.0, 1.0, 1.0].as_ptr(),
                3,
                null_mut(),
                1
            ),
            fmi3Error
        );
        // Unsupported functions answer fmi3Error with a message.
        assert_eq!(fmi3EnterEventMode::<Relax>(c), fmi3Error);
        assert_eq!(fmi3SetTime::<Relax>(c, 0.0), fmi3Error);
        let mut n = 0usize;
        assert_eq!(
            fmi3GetNumberOfVariableDependencies::<Relax>(c, 3, &mut n),
            fmi3Error
        );
    }
    let log = messages("nulls");
    for m in [
        "valueReferences is a null pointer",
        "values is a null pointer",
        "not aligned",
        "lastSuccessfulTime is a null pointer",
        "not created by this instance",
        "nValues = 2",
        "no variable has value reference 99",
        "no UInt8 variable has value reference 1",
        "fmi3GetAdjointDerivative: sensitivity is a null pointer",
        "fmi3EnterEventMode",
    ] {
        assert!(log.iter().any(|l| l.contains(m)), "{m}: {log:?}");
    }
    assert_eq!(phase::<Relax>(c), Phase::StepMode);
    free::<Relax>(c);
}

#[test]
fn freed_and_foreign_states_are_refused() {
    let c = instantiate::<Relax>("states", false);
    let d = instantiate::<Relax>("states-other", false);
    init::<Relax>(c);
    init::<Relax>(d);
    let mut s: fmi3FMUState = null_mut();
    let mut t: fmi3FMUState = null_mut();
    // SAFETY: live instances and state slots.
    unsafe {
        assert_eq!(fmi3GetFMUState::<Relax>(c, &mut s), fmi3OK);
        assert_eq!(fmi3GetFMUState::<Relax>(d, &mut t), fmi3OK);
        // Another instance's state.
        assert_eq!(fmi3SetFMUState::<Relax>(c, t), fmi3Error);
        let kept = s;
        assert_eq!(fmi3FreeFMUState::<Relax>(c, &mut s), fmi3OK);
        assert!(s.is_null());
        assert_eq!(fmi3SetFMUState::<Relax>(c, kept), fmi3Error);
        let mut again = kept;
        assert_eq!(fmi3FreeFMUState::<Relax>(c, &mut again), fmi3Error);
        let mut size = 0usize;
        assert_eq!(
            fmi3SerializedFMUStateSize::<Relax>(c, kept, &mut size),
            fmi3Error
        );
        // Free of NULL is a no-op.
        let mut none: fmi3FMUState = null_mut();
        assert_eq!(fmi3FreeFMUState::<Relax>(c, &mut none), fmi3OK);
    }
    free::<Relax>(c);
    free::<Relax>(d);
}

#[test]
fn do_step_never_returns_early_and_reports_the_time() {
    for early_allowed in [false, true] {
        let c = instantiate::<Relax>("early", early_allowed);
        init::<Relax>(c);
        let mut t = 0.0;
        for _ in 0..5 {
            let s = step::<Relax>(c, t, 0.25);
            t += 0.25;
            assert_eq!((s.status, s.early, s.last), (fmi3OK, FMI3_FALSE, t));
        }
        // A discarded step leaves the FMU at its last successful time, in StepDiscarded: no
        // further step until a state is restored; values stay readable.
        let mut saved: fmi3FMUState = null_mut();
        // SAFETY: a live instance and state slot.
        unsafe { fmi3GetFMUState::<Relax>(c, &mut saved) };
        let s = step::<Relax>(c, t, 2.0);
        assert_eq!((s.status, s.early, s.last), (fmi3Discard, FMI3_FALSE, t));
        assert_eq!(phase::<Relax>(c), Phase::StepDiscarded);
        assert_eq!(get_f64::<Relax>(c, &[0], 1).1, [t]);
        assert_eq!(step::<Relax>(c, t, 0.25).status, fmi3Error);
        // SAFETY: as above.
        unsafe { assert_eq!(fmi3SetFMUState::<Relax>(c, saved), fmi3OK) };
        assert_eq!(phase::<Relax>(c), Phase::StepMode);
        let s = step::<Relax>(c, t, 0.25);
        assert_eq!((s.status, s.last), (fmi3OK, t + 0.25));
        // A step from the wrong time is refused.
        assert_eq!(step::<Relax>(c, 0.0, 0.25).status, fmi3Error);
        free::<Relax>(c);
    }
}

#[test]
fn arrays_enumerations_and_all_or_nothing_sets() {
    let c = instantiate::<Relax>("arrays", false);
    // SAFETY: live instance, valid arrays.
    unsafe {
        assert_eq!(set_f64::<Relax>(c, &[1], &[-1.0]), fmi3Error, "k >= 0");
        // All or nothing: a refused value leaves the others unset.
        assert_eq!(set_f64::<Relax>(c, &[2, 1], &[3.0, -1.0]), fmi3Error);
        assert_eq!(
            set_f64::<Relax>(c, &[3], &[1.0, 2.0, 3.0]),
            fmi3Error,
            "outputs"
        );
        assert_eq!(set_f64::<Relax>(c, &[0], &[1.0]), fmi3Error, "time");
        assert_eq!(
            fmi3SetInt64::<Relax>(c, [8].as_ptr(), 1, [3].as_ptr(), 1),
            fmi3Error
        );
        assert_eq!(
            fmi3SetInt64::<Relax>(c, [8].as_ptr(), 1, [2].as_ptr(), 1),
            fmi3OK
        );
        init::<Relax>(c);
        let mut mode = [0i64];
        assert_eq!(
            fmi3GetInt64::<Relax>(c, [8].as_ptr(), 1, mode.as_mut_ptr(), 1),
            fmi3OK
        );
        assert_eq!(mode, [2]);
        assert_eq!(get_f64::<Relax>(c, &[2], 1).1, [0.0]);
        assert_eq!(set_f64::<Relax>(c, &[2], &[1.0]), fmi3OK);
        assert_eq!(
            set_f64::<Relax>(c, &[1], &[2.0]),
            fmi3Error,
            "fixed after init"
        );
        assert_eq!(step::<Relax>(c, 0.0, 0.5).status, fmi3OK);
        let (s, v) = get_f64::<Relax>(c, &[0, 3, 2], 5);
        assert_eq!(s, fmi3OK);
        let decay = (-2.0f64 * 0.5).exp();
        let y: Vec<f64> = (1..=3).map(|i| f64::from(i) * (1.0 - decay)).collect();
        assert_eq!(v, [0.5, y[0], y[1], y[2], 1.0]);
    }
    free::<Relax>(c);
}

/// Saves, serialises and restores: the continuation from a restored or deserialised state is
/// bit-identical to the original one; reset returns to the instantiated state.
#[test]
fn serialization_round_trip_continues_bit_identically_and_reset_restarts() {
    let c = instantiate::<Relax>("serial", false);
    init::<Relax>(c);
    assert_eq!(set_f64::<Relax>(c, &[2], &[1.5]), fmi3OK);
    for k in 0..3 {
        assert_eq!(step::<Relax>(c, f64::from(k) * 0.1, 0.1).status, fmi3OK);
    }
    let t0 = get_f64::<Relax>(c, &[0], 1).1[0];
    let mut s: fmi3FMUState = null_mut();
    let mut bytes;
    // SAFETY: live instances, state slots and buffers of the sizes given.
    unsafe {
        assert_eq!(fmi3GetFMUState::<Relax>(c, &mut s), fmi3OK);
        let mut size = 0usize;
        assert_eq!(fmi3SerializedFMUStateSize::<Relax>(c, s, &mut size), fmi3OK);
        bytes = vec![0u8; size];
        assert_eq!(
            fmi3SerializeFMUState::<Relax>(c, s, bytes.as_mut_ptr(), size - 1),
            fmi3Error,
            "too small a buffer"
        );
        assert_eq!(
            fmi3SerializeFMUState::<Relax>(c, s, bytes.as_mut_ptr(), size),
            fmi3OK
        );
    }
    let run = |c: fmi3Instance| -> Vec<u64> {
        let mut out = Vec::new();
        let mut t = t0;
        for _ in 0..4 {
            assert_eq!(step::<Relax>(c, t, 0.1).status, fmi3OK);
            t += 0.1;
            out.extend(
                get_f64::<Relax>(c, &[0, 3], 4)
                    .1
                    .iter()
                    .map(|x| x.to_bits()),
            );
        }
        out
    };
    let reference = run(c);
    // SAFETY: as above.
    unsafe {
        assert_eq!(fmi3SetFMUState::<Relax>(c, s), fmi3OK);
    }
    assert_eq!(run(c), reference, "restored state");
    let d = instantiate::<Relax>("serial-2", false);
    let mut r: fmi3FMUState = null_mut();
    // SAFETY: as above.
    unsafe {
        assert_eq!(
            fmi3DeserializeFMUState::<Relax>(d, bytes.as_ptr(), bytes.len(), &mut r),
            fmi3OK
        );
        assert_eq!(fmi3SetFMUState::<Relax>(d, r), fmi3OK);
    }
    assert_eq!(
        phase::<Relax>(d),
        Phase::StepMode,
        "the state carries the mode"
    );
    assert_eq!(run(d), reference, "deserialized state");
    // Damaged bytes are refused.
    let mut bad = bytes.clone();
    bad[20] ^= 1;
    let mut r2: fmi3FMUState = null_mut();
    // SAFETY: as above.
    unsafe {
        assert_eq!(
            fmi3DeserializeFMUState::<Relax>(d, bad.as_ptr(), bad.len(), &mut r2),
            fmi3Error
        );
        assert!(r2.is_null());
        assert_eq!(fmi3Reset::<Relax>(d), fmi3OK);
    }
    assert_eq!(phase::<Relax>(d), Phase::Instantiated);
    init::<Relax>(d);
    assert_eq!(get_f64::<Relax>(d, &[0, 2], 2).1, [0.0, 0.0]);
    free::<Relax>(c);
    free::<Relax>(d);
}

/// An FMI 2 state of the oscillator is refused by its FMI 3 instance (and the other way round
/// is the fmi2 layer's GUID check): the frame carries the standard's identifier.
#[test]
fn fmi2_states_are_refused_and_the_oscillator_simulates() {
    use oscillator::Oscillator;
    let guid = CString::new(fmi2::description::model_guid::<Oscillator>()).unwrap();
    // SAFETY: valid arguments of the fmi2 layer's functions.
    let fmi2_bytes = unsafe {
        let c2 = fmi2::functions::fmi2Instantiate::<Oscillator>(
            c"osc2".as_ptr(),
            fmi2::types::FMI2_CO_SIMULATION,
            guid.as_ptr(),
            null(),
            null(),
            0,
            0,
        );
        assert!(!c2.is_null());
        let mut s: fmi2::types::fmi2FMUstate = null_mut();
        fmi2::functions::fmi2GetFMUstate::<Oscillator>(c2, &mut s);
        let mut n = 0usize;
        fmi2::functions::fmi2SerializedFMUstateSize::<Oscillator>(c2, s, &mut n);
        let mut b = vec![0 as libc::c_char; n];
        fmi2::functions::fmi2SerializeFMUstate::<Oscillator>(c2, s, b.as_mut_ptr(), n);
        fmi2::functions::fmi2FreeInstance::<Oscillator>(c2);
        b.into_iter().map(|x| x as u8).collect::<Vec<u8>>()
    };
    let c = instantiate::<Oscillator>("osc3", false);
    let mut r: fmi3FMUState = null_mut();
    // SAFETY: valid arguments.
    unsafe {
        assert_eq!(
            fmi3DeserializeFMUState::<Oscillator>(c, fmi2_bytes.as_ptr(), fmi2_bytes.len(), &mut r),
            fmi3Error
        );
    }
    assert!(messages("osc3").iter().any(|m| m.contains("GUID")));
    // The oscillator through FMI 3: x(t) of the damped oscillator.
    init::<Oscillator>(c);
    let mut t = 0.0;
    for _ in 0..100 {
        assert_eq!(step::<Oscillator>(c, t, 0.01).status, fmi3OK);
        t += 0.01;
    }
    let x = get_f64::<Oscillator>(c, &[6], 1).1[0];
    let (w, z) = (2.0f64, 0.1f64);
    let wd = w * (1.0 - z * z).sqrt();
    let exact = (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin());
    assert!((x - exact).abs() < 1e-8, "{x} vs {exact}");
    free::<Oscillator>(c);
}

/// The one derivative method of FmuModel: FMI 3 value references become the table's scalar
/// VRs (an array its elements), the knowns and unknowns are checked against FMI 3.0 §2.2.11,
/// sizes are checked, and the adjoint is seedᵀ·J from the same method; the description says
/// both are provided.
#[test]
fn directional_and_adjoint_derivatives_go_through_the_fmu_models_method() {
    let c = instantiate::<Relax>("derivatives", false);
    init::<Relax>(c);
    let mut out = [f64::NAN; 3];
    // SAFETY: live instance, arrays of the lengths given.
    unsafe {
        let d = |adjoint: bool, unknowns: &[u32], knowns: &[u32], seed: &[f64], out: &mut [f64]| {
            let f = if adjoint {
                fmi3GetAdjointDerivative::<Relax>
            } else {
                fmi3GetDirectionalDerivative::<Relax>
            };
            f(
                c,
                unknowns.as_ptr(),
                unknowns.len(),
                knowns.as_ptr(),
                knowns.len(),
                seed.as_ptr(),
                seed.len(),
                out.as_mut_ptr(),
                out.len(),
            )
        };
        assert_eq!(d(false, &[3], &[2], &[2.0], &mut out), fmi3OK);
        assert_eq!(out, [2.0, 4.0, 6.0]);
        // Adjoint: seedᵀ·J = 1·1 + 10·2 + 100·3 for the one known u.
        let mut one = [f64::NAN];
        assert_eq!(d(true, &[3], &[2], &[1.0, 10.0, 100.0], &mut one), fmi3OK);
        assert_eq!(one, [321.0]);
        assert_eq!(d(true, &[3], &[2], &[1.0], &mut one), fmi3Error, "nSeed");
        assert_eq!(
            d(false, &[3], &[2], &[2.0], &mut out[..2]),
            fmi3Error,
            "nSensitivity"
        );
        out = [7.0; 3];
        assert_eq!(
            d(false, &[3], &[6], &[2.0], &mut out),
            fmi3Error,
            "an Int32"
        );
        assert_eq!(
            d(false, &[3], &[1], &[2.0], &mut out),
            fmi3Error,
            "a parameter"
        );
        assert_eq!(
            d(false, &[2], &[2], &[2.0], &mut one),
            fmi3Error,
            "an input"
        );
        assert_eq!(d(false, &[3], &[0], &[2.0], &mut out), fmi3Error, "time");
        assert_eq!(d(false, &[0], &[2], &[2.0], &mut one), fmi3Error, "time");
        assert_eq!(d(false, &[3], &[2], &[f64::NAN], &mut out), fmi3Error);
        assert_eq!(out, [7.0; 3], "a refused call writes nothing");
        // The oscillator provides none: refused with a message.
        let o = instantiate::<oscillator::Oscillator>("derivatives-osc", false);
        init::<oscillator::Oscillator>(o);
        let mut one = [0.0];
        for f in [
            fmi3GetDirectionalDerivative::<oscillator::Oscillator>,
            fmi3GetAdjointDerivative::<oscillator::Oscillator>,
        ] {
            assert_eq!(
                f(
                    o,
                    [6].as_ptr(),
                    1,
                    [5].as_ptr(),
                    1,
                    [1.0].as_ptr(),
                    1,
                    one.as_mut_ptr(),
                    1
                ),
                fmi3Error
            );
        }
        free::<oscillator::Oscillator>(o);
    }
    let log = messages("derivatives");
    for needle in [
        "nSeed = 1 and nSensitivity = 2",
        "known k (vr 1) is not an input or a continuous state",
        "unknown u (vr 2) is not an output or a state derivative",
        "time (vr 0) is the independent variable",
        "seed value NaN is not finite",
    ] {
        assert!(log.iter().any(|m| m.contains(needle)), "{needle}: {log:?}");
    }
    let osc = messages("derivatives-osc");
    assert!(osc
        .iter()
        .any(|m| m.contains("providesDirectionalDerivatives is false")));
    assert!(osc
        .iter()
        .any(|m| m.contains("providesAdjointDerivatives is false")));
    free::<Relax>(c);
    let xml = crate::description::model_description_xml::<Relax>().unwrap();
    assert!(
        xml.contains(r#"providesDirectionalDerivatives="true" providesAdjointDerivatives="true""#)
    );
}

// ----- Model Exchange (FMI 3.0 §3), on the oscillator (states x, v; ẋ = v, v̇ = a).

fn instantiate_me<M: Fmi3Model>(name: &str) -> fmi3Instance {
    let name = CString::new(name).unwrap();
    let token = CString::new(instantiation_token::<M>()).unwrap();
    // SAFETY: valid strings and callback.
    unsafe {
        fmi3InstantiateModelExchange::<M>(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            FMI3_FALSE,
            FMI3_TRUE,
            null_mut(),
            Some(logger),
        )
    }
}

/// The event iteration fmpy runs after initialisation: one update, nothing changed.
fn update<M: Fmi3Model>(c: fmi3Instance) -> (fmi3Status, [u8; 5], f64) {
    let mut b = [7u8; 5];
    let mut next = f64::NAN;
    let [a, t, n, v, d] = &mut b;
    // SAFETY: a live instance and valid out pointers.
    let s = unsafe { fmi3UpdateDiscreteStates::<M>(c, a, t, n, v, d, &mut next) };
    (s, b, next)
}

/// fmi3SetTime, fmi3SetContinuousStates, fmi3GetContinuousStateDerivatives: f(t, x).
fn rhs(c: fmi3Instance, t: f64, x: [f64; 2]) -> [f64; 2] {
    let mut d = [f64::NAN; 2];
    // SAFETY: a live instance and arrays of the lengths given.
    unsafe {
        assert_eq!(fmi3SetTime::<Oscillator>(c, t), fmi3OK);
        assert_eq!(
            fmi3SetContinuousStates::<Oscillator>(c, x.as_ptr(), 2),
            fmi3OK
        );
        assert_eq!(
            fmi3GetContinuousStateDerivatives::<Oscillator>(c, d.as_mut_ptr(), 2),
            fmi3OK
        );
    }
    d
}

use oscillator::Oscillator;

/// RK4 through the FMI 3 ME functions against the analytic solution (the bound of the fmi2
/// ME test, 1e-8), completedIntegratorStep after each step, and the counts and nominals.
#[test]
fn model_exchange_of_the_oscillator_matches_the_analytic_solution() {
    let c = instantiate_me::<Oscillator>("me");
    assert!(!c.is_null());
    assert_eq!(phase::<Oscillator>(c), Phase::Instantiated);
    let mut x = [f64::NAN; 2];
    let (mut nx, mut nz) = (99usize, 99usize);
    let mut nominals = [f64::NAN; 2];
    // SAFETY: the live instance of the test, arrays of the lengths given.
    unsafe {
        assert_eq!(
            fmi3GetNumberOfContinuousStates::<Oscillator>(c, &mut nx),
            fmi3OK
        );
        assert_eq!(
            fmi3GetNumberOfEventIndicators::<Oscillator>(c, &mut nz),
            fmi3OK
        );
        assert_eq!((nx, nz), (2, 0));
        assert_eq!(
            fmi3GetNominalsOfContinuousStates::<Oscillator>(c, nominals.as_mut_ptr(), 2),
            fmi3OK
        );
        assert_eq!(nominals, [1.0, 1.0]);
        init::<Oscillator>(c);
        assert_eq!(phase::<Oscillator>(c), Phase::EventMode);
        let (s, flags, _) = update::<Oscillator>(c);
        assert_eq!((s, flags), (fmi3OK, [FMI3_FALSE; 5]));
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(c), fmi3OK);
        assert_eq!(phase::<Oscillator>(c), Phase::ContinuousTimeMode);
        assert_eq!(
            fmi3GetContinuousStates::<Oscillator>(c, x.as_mut_ptr(), 2),
            fmi3OK
        );
        assert_eq!(x, [1.0, 0.0]);
        assert_eq!(
            fmi3GetEventIndicators::<Oscillator>(c, null_mut(), 0),
            fmi3OK
        );
        let h = 1e-3;
        for k in 0..10_000 {
            let t = k as f64 * h;
            let add = |a: [f64; 2], d: [f64; 2], s: f64| [a[0] + s * d[0], a[1] + s * d[1]];
            let k1 = rhs(c, t, x);
            let k2 = rhs(c, t + h / 2.0, add(x, k1, h / 2.0));
            let k3 = rhs(c, t + h / 2.0, add(x, k2, h / 2.0));
            let k4 = rhs(c, t + h, add(x, k3, h));
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            rhs(c, t + h, x);
            let (mut event, mut terminate) = (7u8, 7u8);
            assert_eq!(
                fmi3CompletedIntegratorStep::<Oscillator>(c, FMI3_TRUE, &mut event, &mut terminate),
                fmi3OK
            );
            assert_eq!((event, terminate), (FMI3_FALSE, FMI3_FALSE));
        }
        // An event mode round trip at the end, then terminate.
        assert_eq!(fmi3EnterEventMode::<Oscillator>(c), fmi3OK);
        assert_eq!(update::<Oscillator>(c).0, fmi3OK);
        assert_eq!(fmi3Terminate::<Oscillator>(c), fmi3OK);
    }
    let (w0, zeta) = (2.0f64, 0.1f64);
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    let t = 10.0;
    let exact = (-zeta * w0 * t).exp() * ((wd * t).cos() + zeta * w0 / wd * (wd * t).sin());
    assert!((x[0] - exact).abs() < 1e-8, "{} vs {exact}", x[0]);
    // The outputs read through fmi3GetFloat64 are the states set.
    assert_eq!(get_f64::<Oscillator>(c, &[6, 7], 2).1, x.to_vec());
    free::<Oscillator>(c);
}

/// The ME state machine refuses what FMI 3.0 §3.2 does not allow, with fmi3Error, a message and
/// nothing changed; CS-only calls on an ME instance and ME calls on a CS instance are refused
/// as such; n, pointers and non-finite values are checked.
#[test]
fn model_exchange_refusals() {
    let c = instantiate_me::<Oscillator>("me-refusals");
    let mut x = [f64::NAN; 2];
    let (mut e, mut t) = (0u8, 0u8);
    // SAFETY: the live instances of the test; null and short arrays the layer must refuse.
    unsafe {
        // Instantiated: no time, no states, no event iteration.
        assert_eq!(fmi3SetTime::<Oscillator>(c, 1.0), fmi3Error);
        assert_eq!(
            fmi3GetContinuousStates::<Oscillator>(c, x.as_mut_ptr(), 2),
            fmi3Error
        );
        assert_eq!(update::<Oscillator>(c).0, fmi3Error);
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(c), fmi3Error);
        init::<Oscillator>(c);
        // EventMode: no states set, no completed step, no second event mode; no doStep ever.
        assert_eq!(
            fmi3SetContinuousStates::<Oscillator>(c, [0.5, 0.5].as_ptr(), 2),
            fmi3Error
        );
        assert_eq!(
            fmi3CompletedIntegratorStep::<Oscillator>(c, FMI3_TRUE, &mut e, &mut t),
            fmi3Error
        );
        assert_eq!(fmi3EnterEventMode::<Oscillator>(c), fmi3Error);
        let (mut a, mut b, mut d, mut last) = (0u8, 0u8, 0u8, 0.0);
        assert_eq!(
            fmi3DoStep::<Oscillator>(c, 0.0, 0.1, 1, &mut a, &mut b, &mut d, &mut last),
            fmi3Error
        );
        assert_eq!(fmi3EnterStepMode::<Oscillator>(c), fmi3Error);
        // A tunable parameter... the oscillator's are fixed: refused after initialisation.
        assert_eq!(set_f64::<Oscillator>(c, &[1], &[2.0]), fmi3Error);
        let mut next = 0.0;
        assert_eq!(
            fmi3UpdateDiscreteStates::<Oscillator>(
                c,
                null_mut(),
                &mut a,
                &mut b,
                &mut d,
                &mut e,
                &mut next
            ),
            fmi3Error
        );
        assert_eq!(phase::<Oscillator>(c), Phase::EventMode);
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(c), fmi3OK);
        // ContinuousTimeMode: n, NaN, null, no event iteration, no second CT mode.
        assert_eq!(
            fmi3SetContinuousStates::<Oscillator>(c, [0.5, 0.5, 0.5].as_ptr(), 3),
            fmi3Error
        );
        assert_eq!(
            fmi3SetContinuousStates::<Oscillator>(c, [0.5, f64::NAN].as_ptr(), 2),
            fmi3Error
        );
        assert_eq!(
            fmi3SetContinuousStates::<Oscillator>(c, null(), 2),
            fmi3Error
        );
        assert_eq!(
            fmi3GetContinuousStateDerivatives::<Oscillator>(c, x.as_mut_ptr(), 1),
            fmi3Error
        );
        assert_eq!(
            fmi3GetEventIndicators::<Oscillator>(c, x.as_mut_ptr(), 1),
            fmi3Error
        );
        assert_eq!(fmi3SetTime::<Oscillator>(c, f64::INFINITY), fmi3Error);
        assert_eq!(
            fmi3CompletedIntegratorStep::<Oscillator>(c, FMI3_TRUE, null_mut(), &mut t),
            fmi3Error
        );
        assert_eq!(update::<Oscillator>(c).0, fmi3Error);
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(c), fmi3Error);
        let mut n = 0usize;
        assert_eq!(
            fmi3GetNumberOfContinuousStates::<Oscillator>(c, null_mut()),
            fmi3Error
        );
        assert_eq!(
            fmi3GetNumberOfContinuousStates::<Oscillator>(c, &mut n),
            fmi3OK
        );
        // The input may be set in continuous time; nothing else changed.
        assert_eq!(set_f64::<Oscillator>(c, &[5], &[0.0]), fmi3OK);
        assert_eq!(phase::<Oscillator>(c), Phase::ContinuousTimeMode);
        assert_eq!(
            fmi3GetContinuousStates::<Oscillator>(c, x.as_mut_ptr(), 2),
            fmi3OK
        );
        assert_eq!(x, [1.0, 0.0]);
        // A Co-Simulation instance refuses the ME functions.
        let cs = instantiate::<Oscillator>("me-refusals-cs", false);
        init::<Oscillator>(cs);
        assert_eq!(fmi3SetTime::<Oscillator>(cs, 0.0), fmi3Error);
        assert_eq!(
            fmi3GetNumberOfContinuousStates::<Oscillator>(cs, &mut n),
            fmi3Error
        );
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(cs), fmi3Error);
        assert_eq!(fmi3EnterEventMode::<Oscillator>(cs), fmi3Error);
        assert_eq!(phase::<Oscillator>(cs), Phase::StepMode);
        free::<Oscillator>(cs);
    }
    let log = messages("me-refusals");
    for needle in [
        "fmi3SetTime may not be called in state Instantiated",
        "fmi3SetContinuousStates may not be called in state EventMode",
        "fmi3CompletedIntegratorStep may not be called in state EventMode",
        "fmi3EnterEventMode may not be called in state EventMode",
        "fmi3DoStep is a CoSimulation function; this instance was created for ModelExchange",
        "discreteStatesNeedUpdate is a null pointer",
        "n = 3, but this FMU has 2 continuous states",
        "state 2 (v) = NaN is not finite",
        "n = 1, but this FMU has 0 event indicators",
        "time = inf is not finite",
        "enterEventMode is a null pointer",
        "fmi3UpdateDiscreteStates may not be called in state ContinuousTimeMode",
    ] {
        assert!(log.iter().any(|m| m.contains(needle)), "{needle}: {log:?}");
    }
    let cs_log = messages("me-refusals-cs");
    assert!(cs_log
        .iter()
        .any(|m| m.contains("fmi3SetTime is a ModelExchange function")));
    assert!(cs_log
        .iter()
        .any(|m| m.contains("fmi3EnterEventMode (hasEventMode is false)")));
    free::<Oscillator>(c);
}

/// FMU states remember the interface: an ME state restores its mode and continues
/// bit-identically, serialised too; a CS instance refuses it, and the other way round.
#[test]
fn model_exchange_states_remember_the_interface() {
    let c = instantiate_me::<Oscillator>("me-states");
    let cs = instantiate::<Oscillator>("me-states-cs", false);
    init::<Oscillator>(c);
    init::<Oscillator>(cs);
    let mut s: fmi3FMUState = null_mut();
    let mut s_cs: fmi3FMUState = null_mut();
    // SAFETY: the live instances and states of the test.
    unsafe {
        update::<Oscillator>(c);
        assert_eq!(fmi3EnterContinuousTimeMode::<Oscillator>(c), fmi3OK);
        rhs(c, 0.5, [0.25, -0.5]);
        assert_eq!(fmi3GetFMUState::<Oscillator>(c, &mut s), fmi3OK);
        let before = rhs(c, 0.5, [0.25, -0.5]);
        rhs(c, 0.7, [0.0, 1.0]);
        assert_eq!(fmi3EnterEventMode::<Oscillator>(c), fmi3OK);
        assert_eq!(fmi3SetFMUState::<Oscillator>(c, s), fmi3OK);
        assert_eq!(phase::<Oscillator>(c), Phase::ContinuousTimeMode);
        let mut x = [f64::NAN; 2];
        assert_eq!(
            fmi3GetContinuousStates::<Oscillator>(c, x.as_mut_ptr(), 2),
            fmi3OK
        );
        assert_eq!(x, [0.25, -0.5]);
        assert_eq!(rhs(c, 0.5, [0.25, -0.5]), before);
        // Serialised and read back into a fresh ME instance.
        let mut n = 0usize;
        assert_eq!(
            fmi3SerializedFMUStateSize::<Oscillator>(c, s, &mut n),
            fmi3OK
        );
        let mut bytes = vec![0u8; n];
        assert_eq!(
            fmi3SerializeFMUState::<Oscillator>(c, s, bytes.as_mut_ptr(), n),
            fmi3OK
        );
        let fresh = instantiate_me::<Oscillator>("me-states-fresh");
        let mut r: fmi3FMUState = null_mut();
        assert_eq!(
            fmi3DeserializeFMUState::<Oscillator>(fresh, bytes.as_ptr(), n, &mut r),
            fmi3OK
        );
        assert_eq!(fmi3SetFMUState::<Oscillator>(fresh, r), fmi3OK);
        assert_eq!(phase::<Oscillator>(fresh), Phase::ContinuousTimeMode);
        assert_eq!(rhs(fresh, 0.5, [0.25, -0.5]), before);
        free::<Oscillator>(fresh);
        // The CS instance refuses the ME bytes; the ME instance a CS state's bytes.
        let mut r2: fmi3FMUState = null_mut();
        assert_eq!(
            fmi3DeserializeFMUState::<Oscillator>(cs, bytes.as_ptr(), n, &mut r2),
            fmi3Error
        );
        assert_eq!(fmi3GetFMUState::<Oscillator>(cs, &mut s_cs), fmi3OK);
        assert_eq!(
            fmi3SerializedFMUStateSize::<Oscillator>(cs, s_cs, &mut n),
            fmi3OK
        );
        let mut cs_bytes = vec![0u8; n];
        fmi3SerializeFMUState::<Oscillator>(cs, s_cs, cs_bytes.as_mut_ptr(), n);
        let mut r3: fmi3FMUState = null_mut();
        assert_eq!(
            fmi3DeserializeFMUState::<Oscillator>(c, cs_bytes.as_ptr(), n, &mut r3),
            fmi3Error
        );
    }
    assert!(messages("me-states-cs")
        .iter()
        .any(|m| m.contains("the serialized state was taken in ModelExchange")));
    assert!(messages("me-states")
        .iter()
        .any(|m| m.contains("the serialized state was taken in CoSimulation")));
    free::<Oscillator>(c);
    free::<Oscillator>(cs);
}

/// The description of an ME-capable model: `<ModelExchange>` beside `<CoSimulation>`, the
/// derivatives' `derivative` attributes by VR and `<ContinuousStateDerivative>` in state order
/// with FMI 2's dependencies; a CS-only model has neither, and its ME instantiation is NULL.
#[test]
fn model_exchange_description() {
    let xml = crate::description::model_description_xml::<Oscillator>().unwrap();
    assert!(xml.contains(
        r#"<ModelExchange modelIdentifier="Oscillator" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="true" providesEvaluateDiscreteStates="false"/>"#
    ));
    assert!(xml.find("<ModelExchange").unwrap() < xml.find("<CoSimulation").unwrap());
    let v = xml.lines().find(|l| l.contains("name=\"v\"")).unwrap();
    assert!(v.contains("derivative=\"6\""), "{v}");
    let a = xml.lines().find(|l| l.contains("name=\"a\"")).unwrap();
    assert!(a.contains("derivative=\"7\""), "{a}");
    let d: Vec<&str> = xml
        .lines()
        .filter(|l| l.contains("<ContinuousStateDerivative"))
        .collect();
    assert_eq!(
        d,
        [
            r#"    <ContinuousStateDerivative valueReference="7" dependencies="7"/>"#,
            r#"    <ContinuousStateDerivative valueReference="9" dependencies="5 6 7"/>"#,
        ]
    );
    let relax = crate::description::model_description_xml::<Relax>().unwrap();
    assert!(!relax.contains("ModelExchange") && !relax.contains("derivative=\""));
    assert!(instantiate_me::<Relax>("me-relax").is_null());
}
