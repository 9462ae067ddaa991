//! Handles that cannot be misused (docs/reliability.md, Handles), through the crane's exported C
//! symbols (`crane_fmu` exports them; declared here as a master's dlsym would see them): a
//! freed, double-freed, foreign (the other standard's, an FMU state), random or never-an-instance
//! component, one whose slot a later instance reuses, and stale or foreign FMU states each answer
//! Error and leave every live instance as it was (its serialized state byte for byte); 64
//! instances on 8 threads step bit-identically to one thread; a logger that calls back into its
//! instance gets Error instead of a deadlock.

use std::ffi::{c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicBool, AtomicPtr, Ordering};
use std::sync::Mutex;

mod common;

use common::vr;
use crane_fmu::Crane;
use fmi2::description::model_guid;
use fmi2::types::*;
use fmi2Status::*;
use fmi3::types::*;

// The crane's C symbols, as a master that dlopens the FMU calls them.
extern "C" {
    fn fmi2Instantiate(
        name: fmi2String,
        kind: i32,
        guid: fmi2String,
        resources: fmi2String,
        functions: *const fmi2CallbackFunctions,
        visible: fmi2Boolean,
        logging_on: fmi2Boolean,
    ) -> fmi2Component;
    fn fmi2FreeInstance(c: fmi2Component);
    fn fmi2SetupExperiment(
        c: fmi2Component,
        tolerance_defined: fmi2Boolean,
        tolerance: f64,
        start: f64,
        stop_defined: fmi2Boolean,
        stop: f64,
    ) -> fmi2Status;
    fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status;
    fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status;
    fn fmi2Reset(c: fmi2Component) -> fmi2Status;
    fn fmi2GetReal(c: fmi2Component, vr: *const u32, n: usize, value: *mut f64) -> fmi2Status;
    fn fmi2SetReal(c: fmi2Component, vr: *const u32, n: usize, value: *const f64) -> fmi2Status;
    fn fmi2DoStep(c: fmi2Component, t: f64, h: f64, no_prior: fmi2Boolean) -> fmi2Status;
    fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status;
    fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status;
    fn fmi2FreeFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status;
    fn fmi2SerializedFMUstateSize(
        c: fmi2Component,
        state: fmi2FMUstate,
        size: *mut usize,
    ) -> fmi2Status;
    fn fmi2SerializeFMUstate(
        c: fmi2Component,
        state: fmi2FMUstate,
        bytes: *mut fmi2Byte,
        size: usize,
    ) -> fmi2Status;

    fn fmi3InstantiateCoSimulation(
        name: fmi3String,
        token: fmi3String,
        resources: fmi3String,
        visible: fmi3Boolean,
        logging_on: fmi3Boolean,
        event_mode_used: fmi3Boolean,
        early_return_allowed: fmi3Boolean,
        required: *const u32,
        n_required: usize,
        environment: fmi3InstanceEnvironment,
        logger: fmi3LogMessageCallback,
        intermediate: fmi3IntermediateUpdateCallback,
    ) -> fmi3Instance;
    fn fmi3FreeInstance(c: fmi3Instance);
    fn fmi3EnterInitializationMode(
        c: fmi3Instance,
        tolerance_defined: fmi3Boolean,
        tolerance: f64,
        start: f64,
        stop_defined: fmi3Boolean,
        stop: f64,
    ) -> fmi3Status;
    fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status;
    fn fmi3GetFloat64(
        c: fmi3Instance,
        vr: *const u32,
        n: usize,
        values: *mut f64,
        n_values: usize,
    ) -> fmi3Status;
    fn fmi3DoStep(
        c: fmi3Instance,
        t: f64,
        h: f64,
        no_prior: fmi3Boolean,
        event: *mut fmi3Boolean,
        terminate: *mut fmi3Boolean,
        early: *mut fmi3Boolean,
        last: *mut f64,
    ) -> fmi3Status;
    fn fmi3GetFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status;
    fn fmi3SetFMUState(c: fmi3Instance, state: fmi3FMUState) -> fmi3Status;
    fn fmi3FreeFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status;
    fn fmi3SerializedFMUStateSize(
        c: fmi3Instance,
        state: fmi3FMUState,
        size: *mut usize,
    ) -> fmi3Status;
    fn fmi3SerializeFMUState(
        c: fmi3Instance,
        state: fmi3FMUState,
        bytes: *mut u8,
        size: usize,
    ) -> fmi3Status;
}

/// What one instance's logger saw, and how it may call back into its instance.
#[derive(Default)]
struct Log {
    messages: Mutex<Vec<(fmi2Status, String)>>,
    /// The instance the logger calls back into while `reenter` is set (once).
    component: AtomicPtr<c_void>,
    reenter: AtomicBool,
    /// The status of the call the logger made from inside a call of its instance.
    nested: Mutex<Option<fmi2Status>>,
}

/// The master's logger, non-variadic: the layer calls it with its five fixed arguments only
/// (every `%` escaped), and on the SysV x86-64 and AAPCS64 ABIs the fixed arguments of a
/// variadic call are passed exactly as those of this function.
extern "C" fn logger(
    env: *mut c_void,
    _name: fmi2String,
    status: fmi2Status,
    _category: fmi2String,
    message: fmi2String,
) {
    // SAFETY: env is the Log this test passed as componentEnvironment, alive while the instance
    // is; message is the layer's NUL-terminated string.
    let (log, text) = unsafe {
        (
            &*(env as *const Log),
            CStr::from_ptr(message).to_string_lossy().into_owned(),
        )
    };
    log.messages.lock().unwrap().push((status, text));
    if log.reenter.swap(false, Ordering::SeqCst) {
        let mut x = 0.0;
        let c = log.component.load(Ordering::SeqCst);
        // SAFETY: one vr and one value; c is this logger's own instance, inside one of its calls.
        let status = unsafe { fmi2GetReal(c, &vr("airship.x"), 1, &mut x) };
        *log.nested.lock().unwrap() = Some(status);
    }
}

type VariadicLogger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

/// An initialised FMI 2 Co-Simulation instance with its log.
struct Fmu2 {
    c: fmi2Component,
    log: Box<Log>,
}

impl Fmu2 {
    fn new(name: &str) -> Fmu2 {
        let log = Box::<Log>::default();
        // SAFETY: see `logger`: the layer calls it with the fixed arguments only.
        let logger: VariadicLogger = unsafe {
            std::mem::transmute::<extern "C" fn(_, _, _, _, _), VariadicLogger>(
                logger as extern "C" fn(_, _, _, _, _),
            )
        };
        let callbacks = fmi2CallbackFunctions {
            logger: Some(logger),
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: &*log as *const Log as *mut c_void,
        };
        let name = CString::new(name).unwrap();
        let guid = CString::new(model_guid::<Crane>()).unwrap();
        // SAFETY: valid strings and callbacks for the call.
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                null(),
                &callbacks,
                FMI2_FALSE,
                FMI2_FALSE,
            )
        };
        assert!(!c.is_null());
        log.component.store(c, Ordering::SeqCst);
        // SAFETY: a live instance.
        unsafe {
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
            assert_eq!(fmi2EnterInitializationMode(c), fmi2OK);
            assert_eq!(fmi2ExitInitializationMode(c), fmi2OK);
        }
        Fmu2 { c, log }
    }

    fn real(&self, name: &str) -> f64 {
        let mut x = f64::NAN;
        // SAFETY: a live instance, one vr and one value.
        assert_eq!(unsafe { fmi2GetReal(self.c, &vr(name), 1, &mut x) }, fmi2OK);
        x
    }

    fn step(&self, t: f64) {
        // SAFETY: a live instance.
        assert_eq!(unsafe { fmi2DoStep(self.c, t, 0.01, FMI2_TRUE) }, fmi2OK);
    }

    /// The instance's whole state, serialized (through a state that is freed again).
    fn bytes(&self) -> Vec<u8> {
        let mut s: fmi2FMUstate = null_mut();
        let mut size = 0usize;
        // SAFETY: a live instance and valid out pointers and buffer.
        unsafe {
            assert_eq!(fmi2GetFMUstate(self.c, &mut s), fmi2OK);
            assert_eq!(fmi2SerializedFMUstateSize(self.c, s, &mut size), fmi2OK);
            let mut out = vec![0u8; size];
            assert_eq!(
                fmi2SerializeFMUstate(self.c, s, out.as_mut_ptr().cast(), size),
                fmi2OK
            );
            assert_eq!(fmi2FreeFMUstate(self.c, &mut s), fmi2OK);
            out
        }
    }

    fn errors(&self) -> Vec<String> {
        self.log
            .messages
            .lock()
            .unwrap()
            .iter()
            .filter(|(s, _)| *s == fmi2Error)
            .map(|(_, m)| m.clone())
            .collect()
    }

    fn last_error(&self) -> String {
        self.errors().last().cloned().unwrap_or_default()
    }
}

impl Drop for Fmu2 {
    fn drop(&mut self) {
        // SAFETY: the instance this test created (a second free is harmless).
        unsafe { fmi2FreeInstance(self.c) };
    }
}

/// Every call a stale or foreign component may come with: each must answer fmi2Error.
fn every_call_refuses(c: fmi2Component, what: &str) {
    let mut x = [0.0f64];
    let mut s: fmi2FMUstate = null_mut();
    let mut size = 0usize;
    // SAFETY: a value that is not a live instance, which the layer must refuse without touching
    // it; the other arguments are valid.
    unsafe {
        assert_eq!(
            fmi2GetReal(c, &vr("airship.x"), 1, x.as_mut_ptr()),
            fmi2Error,
            "{what}"
        );
        assert_eq!(fmi2SetReal(c, &vr("in.FA"), 1, &100.0), fmi2Error, "{what}");
        assert_eq!(fmi2DoStep(c, 0.0, 0.01, FMI2_TRUE), fmi2Error, "{what}");
        assert_eq!(fmi2Reset(c), fmi2Error, "{what}");
        assert_eq!(fmi2GetFMUstate(c, &mut s), fmi2Error, "{what}");
        assert!(s.is_null(), "{what}");
        assert_eq!(
            fmi2SerializedFMUstateSize(c, s, &mut size),
            fmi2Error,
            "{what}"
        );
        fmi2FreeInstance(c);
    }
}

#[test]
fn stale_freed_foreign_and_random_components_are_refused_and_the_live_instance_keeps_its_state() {
    let a = Fmu2::new("A");
    let stale = a.c;
    drop(a); // fmi2FreeInstance
    let b = Fmu2::new("B");
    for t in 0..50 {
        b.step(t as f64 * 0.01);
    }
    let before = b.bytes();
    let x_before = b.real("airship.x");

    // Use after free and double free of A (whose slot B may well have taken).
    every_call_refuses(stale, "freed A");
    // SAFETY: a freed handle, which the layer must ignore.
    unsafe { fmi2FreeInstance(stale) };
    // The generations before and after B's in its slot (A's, if B took A's slot, is one of
    // them), B's handle with a high generation bit flipped, and with a salt bit flipped (what
    // another loaded copy's handle looks like). (Not a flipped index bit: that may be the live
    // instance of a test running in parallel.) 64-bit layout: generation from bit 20, salt
    // from bit 40 (fmu/handles).
    let raw = b.c as usize;
    for (k, c) in [
        raw + (1 << 20),
        raw - (1 << 20),
        raw + (2 << 20),
        raw ^ (1 << 36),
        raw ^ (1 << 40),
    ]
    .into_iter()
    .enumerate()
    {
        every_call_refuses(
            std::ptr::without_provenance_mut(c),
            &format!("neighbour {k}"),
        );
    }
    // Random integers (an LCG: the same values every run).
    let mut r: u64 = 0x2545_f491_4f6c_dd1d;
    for k in 0..200 {
        r = r
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let c = std::ptr::without_provenance_mut(r as usize | usize::from(k % 2 == 0));
        every_call_refuses(c, &format!("random {r:#x}"));
    }
    for c in [1usize, 8, 0x1000, 0xdead_beef, usize::MAX, usize::MAX - 7] {
        every_call_refuses(std::ptr::without_provenance_mut(c), &format!("{c:#x}"));
    }
    // Memory that was never an instance, filled with the old magic numbers (on the stack and on
    // the heap): a pointer to it is just another integer now.
    let mut stack = [0u64; 64];
    stack.fill(u64::from_le_bytes(*b"FMI2INST"));
    every_call_refuses(stack.as_mut_ptr().cast(), "stack buffer");
    let mut heap = vec![u64::from_le_bytes(*b"FMI2INST"); 4096];
    every_call_refuses(heap.as_mut_ptr().cast(), "heap buffer");
    heap.fill(u64::from_le_bytes(*b"FMI3INST"));
    every_call_refuses(heap.as_mut_ptr().cast(), "heap buffer (FMI 3 magic)");
    // An FMU state is not a component.
    let mut s: fmi2FMUstate = null_mut();
    // SAFETY: a live instance and a state slot.
    assert_eq!(unsafe { fmi2GetFMUstate(b.c, &mut s) }, fmi2OK);
    every_call_refuses(s, "an FMU state");
    // SAFETY: B's own state.
    assert_eq!(unsafe { fmi2FreeFMUstate(b.c, &mut s) }, fmi2OK);

    // None of it touched B: the same state byte for byte, and it goes on stepping.
    assert_eq!(b.bytes(), before);
    assert_eq!(b.real("airship.x").to_bits(), x_before.to_bits());
    assert!(b.errors().is_empty(), "{:?}", b.errors());
    b.step(0.5);
    assert_ne!(b.bytes(), before);
}

/// A master that frees A and instantiates B gets B in A's slot (the registry reuses the most
/// recently freed slot, as an allocator reuses an address): A's handle must still be dead.
#[test]
fn a_handle_whose_slot_was_reused_is_refused() {
    // Other tests instantiate in parallel and may take the slot first: try until B reuses it.
    for _ in 0..100 {
        let a = Fmu2::new("A");
        let stale = a.c;
        drop(a);
        let b = Fmu2::new("B");
        // The slot index: the low 20 bits (fmu/handles).
        if (b.c as usize) & 0xF_FFFF != (stale as usize) & 0xF_FFFF {
            continue;
        }
        assert_ne!(b.c, stale, "a reused slot has a new generation");
        b.step(0.0);
        let before = b.bytes();
        every_call_refuses(stale, "A after B took its slot");
        assert_eq!(b.bytes(), before);
        assert!(b.errors().is_empty(), "{:?}", b.errors());
        b.step(0.01);
        return;
    }
    panic!("B never reused A's slot");
}

#[test]
fn stale_and_foreign_fmu_states_are_refused_with_a_message() {
    let a = Fmu2::new("A");
    let b = Fmu2::new("B");
    a.step(0.0);
    b.step(0.0);
    b.step(0.01);
    let mut sa: fmi2FMUstate = null_mut();
    let mut sb: fmi2FMUstate = null_mut();
    let before = b.bytes();
    // SAFETY: live instances and state slots; every state handle is only compared.
    unsafe {
        assert_eq!(fmi2GetFMUstate(a.c, &mut sa), fmi2OK);
        assert_eq!(fmi2GetFMUstate(b.c, &mut sb), fmi2OK);
        // Another instance's state.
        assert_eq!(fmi2SetFMUstate(b.c, sa), fmi2Error);
        assert!(
            b.last_error().contains("another instance's"),
            "{}",
            b.last_error()
        );
        let mut size = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(b.c, sa, &mut size), fmi2Error);
        let mut other = sa;
        assert_eq!(fmi2FreeFMUstate(b.c, &mut other), fmi2Error);
        assert_eq!(other, sa, "a refused free leaves the master's handle");
        // A freed state, and a double free.
        let kept = sb;
        assert_eq!(fmi2FreeFMUstate(b.c, &mut sb), fmi2OK);
        assert!(sb.is_null());
        assert_eq!(fmi2SetFMUstate(b.c, kept), fmi2Error);
        assert!(b.last_error().contains("was freed"), "{}", b.last_error());
        let mut again = kept;
        assert_eq!(fmi2FreeFMUstate(b.c, &mut again), fmi2Error);
        assert_eq!(fmi2SerializedFMUstateSize(b.c, kept, &mut size), fmi2Error);
        // Random values, a pointer to memory, an instance handle.
        let buffer = [0u8; 256];
        for s in [
            std::ptr::without_provenance_mut(0xdead_beef),
            std::ptr::without_provenance_mut(usize::MAX),
            std::ptr::without_provenance_mut((kept as usize) + (1 << 20)),
            buffer.as_ptr() as *mut c_void,
            b.c,
        ] {
            let n = b.errors().len();
            assert_eq!(fmi2SetFMUstate(b.c, s), fmi2Error, "{s:p}");
            assert_eq!(b.errors().len(), n + 1, "logged: {s:p}");
        }
        // The state of a freed instance.
        let a_state = sa;
        let a_handle = a.c;
        drop(a);
        assert_eq!(fmi2SetFMUstate(b.c, a_state), fmi2Error);
        assert!(b.last_error().contains("was freed"), "{}", b.last_error());
        // A bad component with a good state: just the status, nothing logged anywhere.
        let n = b.errors().len();
        assert_eq!(fmi2SetFMUstate(a_handle, a_state), fmi2Error);
        let mut st = a_state;
        assert_eq!(fmi2FreeFMUstate(a_handle, &mut st), fmi2Error);
        assert_eq!(b.errors().len(), n);
    }
    // B itself never changed.
    assert_eq!(b.bytes(), before);
    b.step(0.02);
}

/// A logger that calls fmi2GetReal on its own instance from inside a call of that instance
/// gets fmi2Error and a message, instead of a deadlock or a second mutable access.
#[test]
fn a_logger_calling_back_into_its_instance_gets_an_error_not_a_deadlock() {
    let f = Fmu2::new("reentrant");
    f.step(0.0);
    let before = f.bytes();
    f.log.reenter.store(true, Ordering::SeqCst);
    let mut x = 0.0;
    // An unknown value reference: the layer logs the refusal, and the logger calls back.
    // SAFETY: a live instance, one vr and one value.
    assert_eq!(unsafe { fmi2GetReal(f.c, &99_999, 1, &mut x) }, fmi2Error);
    assert_eq!(*f.log.nested.lock().unwrap(), Some(fmi2Error));
    let errors = f.errors();
    assert!(
        errors[0].contains("no Real variable has value reference 99999"),
        "{errors:?}"
    );
    assert!(
        errors[1].contains("fmi2GetReal: the instance is busy with another call"),
        "{errors:?}"
    );
    assert_eq!(errors.len(), 2);
    // The instance is free again and unchanged.
    assert_eq!(f.bytes(), before);
    f.step(0.01);
}

/// The outputs compared across runs: every step, bit for bit.
const OUTPUTS: [&str; 4] = ["airship.x", "cable.theta", "cable.delta", "force.FC"];

/// 10 s of the gust scenario (the default experiment) on instance `k` (its own gust amplitude,
/// so that instances that got mixed up would show), as the bits of every output every step.
fn gust_run_step(c: fmi2Component, step: usize, out: &mut Vec<u64>) {
    let vrs: Vec<u32> = OUTPUTS.iter().map(|n| vr(n)).collect();
    let mut y = [0.0; OUTPUTS.len()];
    // SAFETY: a live instance of this thread; arrays of the lengths given.
    unsafe {
        assert_eq!(fmi2DoStep(c, step as f64 * 0.01, 0.01, FMI2_TRUE), fmi2OK);
        assert_eq!(
            fmi2GetReal(c, vrs.as_ptr(), vrs.len(), y.as_mut_ptr()),
            fmi2OK
        );
    }
    out.extend(y.iter().map(|v| v.to_bits()));
}

fn gust_instance(k: usize) -> Fmu2 {
    let f = Fmu2::new(&format!("gust{k}"));
    let amplitude = 1.0 + 0.05 * k as f64;
    // SAFETY: a live instance, one vr and one value; the gust amplitude is tunable.
    let status = unsafe { fmi2SetReal(f.c, &vr("gust.A"), 1, &amplitude) };
    assert_eq!(status, fmi2OK, "{}", f.last_error());
    f
}

const INSTANCES: usize = 64;
const THREADS: usize = 8;
const STEPS: usize = 1000;

#[test]
fn sixty_four_instances_on_eight_threads_equal_one_thread_bit_for_bit() {
    // One thread, one instance after the other.
    let single: Vec<Vec<u64>> = (0..INSTANCES)
        .map(|k| {
            let f = gust_instance(k);
            let mut out = Vec::new();
            for s in 0..STEPS {
                gust_run_step(f.c, s, &mut out);
            }
            out
        })
        .collect();
    // Eight threads, each stepping its eight instances in turn, all at once.
    let fmus: Vec<Fmu2> = (0..INSTANCES).map(gust_instance).collect();
    let handles: Vec<usize> = fmus.iter().map(|f| f.c as usize).collect();
    let parallel: Vec<Vec<u64>> = std::thread::scope(|scope| {
        let threads: Vec<_> = (0..THREADS)
            .map(|t| {
                let mine: Vec<(usize, usize)> = handles
                    .iter()
                    .copied()
                    .enumerate()
                    .skip(t)
                    .step_by(THREADS)
                    .collect();
                scope.spawn(move || {
                    let mut outs = vec![Vec::new(); mine.len()];
                    for s in 0..STEPS {
                        for (j, &(_, c)) in mine.iter().enumerate() {
                            gust_run_step(std::ptr::without_provenance_mut(c), s, &mut outs[j]);
                        }
                    }
                    mine.into_iter()
                        .map(|(k, _)| k)
                        .zip(outs)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all = vec![Vec::new(); INSTANCES];
        for t in threads {
            for (k, out) in t.join().unwrap() {
                all[k] = out;
            }
        }
        all
    });
    for k in 0..INSTANCES {
        assert_eq!(parallel[k].len(), STEPS * OUTPUTS.len());
        assert!(parallel[k] == single[k], "instance {k} differs");
    }
    // The amplitudes differ, so the runs do: a mix-up could not pass.
    assert_ne!(single[0], single[1]);
    for f in &fmus {
        assert!(f.errors().is_empty(), "{:?}", f.errors());
    }
}

// ----- FMI 3.0.

/// The FMI 3 logger: the messages, into the Mutex passed as instanceEnvironment.
unsafe extern "C" fn logger3(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    _category: fmi3String,
    message: fmi3String,
) {
    // SAFETY: env is the test's Mutex, alive while the instance is; message is NUL-terminated.
    let (log, text) = unsafe {
        (
            &*(env as *const Mutex<Vec<(fmi3Status, String)>>),
            CStr::from_ptr(message).to_string_lossy().into_owned(),
        )
    };
    log.lock().unwrap().push((status, text));
}

struct Fmu3 {
    c: fmi3Instance,
    log: Box<Mutex<Vec<(fmi3Status, String)>>>,
}

impl Fmu3 {
    fn new(name: &str) -> Fmu3 {
        let log = Box::new(Mutex::new(Vec::new()));
        let name = CString::new(name).unwrap();
        let token = CString::new(fmi3::instance::instantiation_token::<Crane>()).unwrap();
        // SAFETY: valid strings and callback.
        let c = unsafe {
            fmi3InstantiateCoSimulation(
                name.as_ptr(),
                token.as_ptr(),
                null(),
                FMI3_FALSE,
                FMI3_FALSE,
                FMI3_FALSE,
                FMI3_FALSE,
                null(),
                0,
                &*log as *const _ as *mut c_void,
                Some(logger3),
                None,
            )
        };
        assert!(!c.is_null());
        // SAFETY: a live instance.
        unsafe {
            assert_eq!(
                fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0),
                fmi3Status::fmi3OK
            );
            assert_eq!(fmi3ExitInitializationMode(c), fmi3Status::fmi3OK);
        }
        Fmu3 { c, log }
    }

    fn step(&self, t: f64) -> fmi3Status {
        let (mut e, mut term, mut early, mut last) = (0u8, 0u8, 0u8, 0.0);
        // SAFETY: valid out pointers; c may be anything (the layer checks it).
        unsafe { fmi3DoStep(self.c, t, 0.01, 1, &mut e, &mut term, &mut early, &mut last) }
    }

    fn bytes(&self) -> Vec<u8> {
        let mut s: fmi3FMUState = null_mut();
        let mut size = 0usize;
        // SAFETY: a live instance and valid out pointers and buffer.
        unsafe {
            assert_eq!(fmi3GetFMUState(self.c, &mut s), fmi3Status::fmi3OK);
            assert_eq!(
                fmi3SerializedFMUStateSize(self.c, s, &mut size),
                fmi3Status::fmi3OK
            );
            let mut out = vec![0u8; size];
            assert_eq!(
                fmi3SerializeFMUState(self.c, s, out.as_mut_ptr(), size),
                fmi3Status::fmi3OK
            );
            assert_eq!(fmi3FreeFMUState(self.c, &mut s), fmi3Status::fmi3OK);
            out
        }
    }

    fn last(&self) -> String {
        self.log
            .lock()
            .unwrap()
            .last()
            .map(|(_, m)| m.clone())
            .unwrap_or_default()
    }
}

impl Drop for Fmu3 {
    fn drop(&mut self) {
        // SAFETY: the instance this test created (a second free is harmless).
        unsafe { fmi3FreeInstance(self.c) };
    }
}

fn every_fmi3_call_refuses(c: fmi3Instance, what: &str) {
    use fmi3Status::fmi3Error;
    let mut x = [0.0f64];
    let mut s: fmi3FMUState = null_mut();
    let (mut e, mut term, mut early, mut last) = (0u8, 0u8, 0u8, 0.0);
    // SAFETY: a value that is not a live FMI 3 instance, which the layer must refuse without
    // touching it; the other arguments are valid.
    unsafe {
        assert_eq!(
            fmi3GetFloat64(c, &vr("airship.x"), 1, x.as_mut_ptr(), 1),
            fmi3Error,
            "{what}"
        );
        assert_eq!(
            fmi3DoStep(c, 0.0, 0.01, 1, &mut e, &mut term, &mut early, &mut last),
            fmi3Error,
            "{what}"
        );
        assert_eq!(fmi3GetFMUState(c, &mut s), fmi3Error, "{what}");
        assert!(s.is_null());
        fmi3FreeInstance(c);
    }
}

#[test]
fn fmi3_and_fmi2_handles_are_foreign_to_each_other_and_stale_ones_are_refused() {
    use fmi3Status::*;
    let two = Fmu2::new("two");
    let three = Fmu3::new("three");
    assert_eq!(three.step(0.0), fmi3OK);
    two.step(0.0);
    let (b2, b3) = (two.bytes(), three.bytes());
    // Each standard's instance in the other's functions (fmi2FreeInstance included).
    every_call_refuses(three.c, "an FMI 3 instance in fmi2 functions");
    every_fmi3_call_refuses(two.c, "an FMI 2 instance in fmi3 functions");
    // Each standard's FMU state in the other's.
    let mut s2: fmi2FMUstate = null_mut();
    let mut s3: fmi3FMUState = null_mut();
    // SAFETY: live instances and state slots; states are only compared.
    unsafe {
        assert_eq!(fmi2GetFMUstate(two.c, &mut s2), fmi2OK);
        assert_eq!(fmi3GetFMUState(three.c, &mut s3), fmi3OK);
        assert_eq!(fmi2SetFMUstate(two.c, s3), fmi2Error);
        assert_eq!(fmi3SetFMUState(three.c, s2), fmi3Error);
        assert!(
            three.last().contains("not created by this instance"),
            "{}",
            three.last()
        );
        assert_eq!(fmi2FreeFMUstate(two.c, &mut s2), fmi2OK);
        // Freed and double-freed FMI 3 states.
        let kept = s3;
        assert_eq!(fmi3FreeFMUState(three.c, &mut s3), fmi3OK);
        assert_eq!(fmi3SetFMUState(three.c, kept), fmi3Error);
        assert!(three.last().contains("was freed"), "{}", three.last());
        let mut again = kept;
        assert_eq!(fmi3FreeFMUState(three.c, &mut again), fmi3Error);
    }
    // Random values and memory that was never an instance.
    let mut heap = vec![u64::from_le_bytes(*b"FMI3INST"); 512];
    every_fmi3_call_refuses(heap.as_mut_ptr().cast(), "heap buffer");
    for c in [
        1usize,
        0xdead_beef,
        usize::MAX,
        (three.c as usize) ^ (1 << 20),
    ] {
        every_fmi3_call_refuses(std::ptr::without_provenance_mut(c), &format!("{c:#x}"));
    }
    assert_eq!(two.bytes(), b2);
    assert_eq!(three.bytes(), b3);
    // Use after free, double free, reuse of the slot, the state of a freed instance.
    let other = Fmu3::new("other");
    let mut so: fmi3FMUState = null_mut();
    // SAFETY: a live instance and a state slot.
    assert_eq!(unsafe { fmi3GetFMUState(other.c, &mut so) }, fmi3OK);
    let stale = other.c;
    drop(other);
    let fresh = Fmu3::new("fresh");
    let before = fresh.bytes();
    every_fmi3_call_refuses(stale, "freed FMI 3 instance");
    // SAFETY: a freed handle and a state of a freed instance: both refused.
    unsafe {
        fmi3FreeInstance(stale);
        assert_eq!(fmi3SetFMUState(fresh.c, so), fmi3Error);
    }
    assert!(fresh.last().contains("was freed"), "{}", fresh.last());
    assert_eq!(fresh.bytes(), before);
    assert_eq!(fresh.step(0.0), fmi3OK);
    assert_eq!(three.step(0.01), fmi3OK);
}

#[test]
fn freeing_an_instance_frees_its_states() {
    let f = Fmu2::new("states");
    let mut states = [null_mut(); 5];
    for s in &mut states {
        // SAFETY: a live instance and a state slot.
        assert_eq!(unsafe { fmi2GetFMUstate(f.c, s) }, fmi2OK);
    }
    let count = |c| fmi2::functions::with_instance::<Crane, _>(c, |i| i.state_count());
    assert_eq!(count(f.c), Some(5));
    let g = Fmu2::new("witness");
    drop(f);
    for s in states {
        // SAFETY: a live instance; the states are only compared.
        assert_eq!(unsafe { fmi2SetFMUstate(g.c, s) }, fmi2Error);
        assert!(g.last_error().contains("was freed"), "{}", g.last_error());
    }
    assert_eq!(count(g.c), Some(0));
}
