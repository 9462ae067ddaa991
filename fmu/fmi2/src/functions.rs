//! The fmi2 functions of FMI 2.0 (the 34 of Co-Simulation and the 10 of Model Exchange only),
//! generic over the model; [`crate::export_fmi2!`]
//! exports them with their standard names for the one model a binary carries. Every function
//! checks its pointers and its state before anything else, and no panic crosses the boundary: a
//! caught panic answers fmi2Fatal.
//!
//! An fmi2Component is a handle of [`INSTANCES`] (the `handles` crate: a slot index and its
//! generation, never an address), looked up before anything else: a freed, foreign or random
//! component, or one whose slot a later instance reuses, answers fmi2Error and touches nothing
//! (no callbacks can be trusted then, so nothing is logged). A live instance is taken by
//! `try_lock`: a concurrent or re-entrant call on it (a logger that calls back into the FMU)
//! answers fmi2Error with a log message instead of waiting for ever. Docs: docs/reliability.md,
//! Handles.

#![allow(non_snake_case)]
#![allow(clippy::missing_safety_doc)]

use std::any::Any;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex, MutexGuard};

use handles::unload::User;
use handles::Registry;

use libc::size_t;

use crate::instance::{allowed, log_to, Failure, Instance, Interface, Outcome};
use crate::types::*;
use crate::variables::{BaseType, Value};
use crate::FmuModel;

use fmi2Status::*;

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

/// What the registry holds for one instance: the instance behind its own lock, and a copy of
/// what it takes to tell the master, without that lock, that the instance is busy.
struct Entry<M: FmuModel> {
    name: CString,
    callbacks: Option<fmi2CallbackFunctions>,
    instance: Mutex<Instance<M>>,
    /// Keeps the model's process-wide tables while the instance lives (docs/reliability.md,
    /// Memory): the library frees them at unload only when no instance holds one.
    _user: User,
}

// SAFETY: Instance<M> is Send (see there) and behind a Mutex; `name` is plain data; the
// callbacks are the master's function and environment pointers, only ever passed to the
// master's logger (from the thread the master calls from), never dereferenced here.
unsafe impl<M: FmuModel> Send for Entry<M> {}
// SAFETY: as for Send: shared access reads `name` and copies the callback pointers only.
unsafe impl<M: FmuModel> Sync for Entry<M> {}

/// Every live instance of this layer, of every model: an `Entry<M>` behind `dyn Any`, so that
/// a handle of another model's instance fails the downcast like any foreign value.
static INSTANCES: Registry<Arc<dyn Any + Send + Sync>> = Registry::new(1);

/// The live instance of model M a component names, if any (nothing is dereferenced).
fn entry<M: FmuModel>(c: fmi2Component) -> Option<Arc<Entry<M>>> {
    INSTANCES.get_ptr(c)?.downcast::<Entry<M>>().ok()
}

/// The instance's lock, or None (logged: fmi2Error) while another call holds it: a concurrent
/// call from another thread, or a re-entrant one from a callback of this thread.
fn lock<'a, M: FmuModel>(
    entry: &'a Entry<M>,
    function: &str,
) -> Option<MutexGuard<'a, Instance<M>>> {
    handles::lock_or_report(&entry.instance, || {
        log_to(
            entry.callbacks.as_ref(),
            &entry.name,
            fmi2Error,
            "logStatusError",
            &handles::busy(function),
        )
    })
}

/// Runs `f` on a registered instance and tells what it returns; None if `c` names no live
/// instance of model M or the instance is busy. For tests and hosts that link the layer.
pub fn with_instance<M: FmuModel, R>(
    c: fmi2Component,
    f: impl FnOnce(&Instance<M>) -> R,
) -> Option<R> {
    let entry = entry::<M>(c)?;
    let guard = lock(&entry, "with_instance")?;
    Some(f(&guard))
}

/// Runs `f` on a checked instance in an allowed state, catching any panic.
fn call<M: FmuModel>(
    c: fmi2Component,
    function: &str,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Outcome,
) -> fmi2Status {
    let Some(entry) = entry::<M>(c) else {
        return fmi2Error;
    };
    let Some(mut guard) = lock(&entry, function) else {
        return fmi2Error;
    };
    let inst = &mut *guard;
    let result = catch_unwind(AssertUnwindSafe(|| {
        let outcome = inst.check_phase(function, mask).and_then(|()| f(inst));
        inst.finish(function, outcome)
    }));
    match result {
        Ok(status) => status,
        Err(p) => inst.fatal(function, &panic_text(p.as_ref())),
    }
}

/// [`call`] for a function of one interface only: refused (fmi2Error, logged, nothing changed)
/// on an instance of the other.
fn call_only<M: FmuModel>(
    c: fmi2Component,
    function: &str,
    interface: Interface,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Outcome,
) -> fmi2Status {
    call::<M>(c, function, u32::MAX, |i| {
        i.check_interface(function, interface)?;
        i.check_phase(function, mask)?;
        f(i)
    })
}

/// Checks a master's array argument: null, misaligned or impossibly long is refused.
fn check_array<T>(ptr: *const T, n: size_t, what: &str) -> Result<(), Failure> {
    if ptr.is_null() {
        Err(Failure::Refused(format!("{what} is a null pointer")))
    } else if !ptr.is_aligned() {
        Err(Failure::Refused(format!("{what} is not aligned")))
    } else if n
        .checked_mul(std::mem::size_of::<T>())
        .is_none_or(|b| b > isize::MAX as usize)
    {
        Err(Failure::Refused(format!(
            "{what} has an impossible length {n}"
        )))
    } else {
        Ok(())
    }
}

/// A master's array argument: empty when n = 0, refused when null.
///
/// # Safety
/// A non-null pointer must be valid for the elements named, for the duration of the call: what
/// FMI asks of every master. Null, misaligned and impossibly long arguments are refused here.
unsafe fn slice<'a, T>(ptr: *const T, n: size_t, what: &str) -> Result<&'a [T], Failure> {
    if n == 0 {
        return Ok(&[]);
    }
    check_array(ptr, n, what)?;
    // SAFETY: not null, aligned and of a possible length (checked); the caller guarantees n
    // readable elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

/// A master's output array, written element by element (its contents may be garbage).
///
/// # Safety
/// A non-null pointer must be valid for the elements named, for the duration of the call: what
/// FMI asks of every master. Null, misaligned and impossibly long arguments are refused here.
unsafe fn slice_mut<'a, T>(ptr: *mut T, n: size_t, what: &str) -> Result<&'a mut [T], Failure> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_array(ptr, n, what)?;
    // SAFETY: not null, aligned and of a possible length (checked); the caller guarantees n
    // writable elements that nothing else references during the call.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
}

/// A master's output location for one value of a type valid for any bit pattern.
///
/// # Safety
/// A non-null pointer must be valid for the elements named, for the duration of the call: what
/// FMI asks of every master. Null, misaligned and impossibly long arguments are refused here.
unsafe fn out_ptr<'a, T: Copy>(ptr: *mut T, what: &str) -> Result<&'a mut T, Failure> {
    check_array(ptr, 1, what)?;
    // SAFETY: not null and aligned (checked); the caller guarantees one writable element, and T
    // is valid for any bit pattern.
    Ok(unsafe { &mut *ptr })
}

/// Writes one value through a master's pointer without reading what is there.
///
/// # Safety
/// A non-null pointer must be valid for the elements named, for the duration of the call: what
/// FMI asks of every master. Null, misaligned and impossibly long arguments are refused here.
unsafe fn write_out<T>(ptr: *mut T, value: T, what: &str) -> Result<(), Failure> {
    check_array(ptr, 1, what)?;
    // SAFETY: not null and aligned (checked); the caller guarantees one writable element.
    unsafe { ptr.write(value) };
    Ok(())
}

///
/// # Safety
/// A non-null pointer must be valid for the elements named, for the duration of the call: what
/// FMI asks of every master. Null, misaligned and impossibly long arguments are refused here.
unsafe fn text<'a>(s: fmi2String) -> Option<&'a str> {
    if s.is_null() {
        None
    } else {
        // SAFETY: not null; the caller guarantees a NUL-terminated string.
        unsafe { CStr::from_ptr(s) }.to_str().ok()
    }
}

fn unsupported(what: &str) -> Outcome {
    Err(Failure::Refused(format!(
        "{what} is not supported by this FMU"
    )))
}

pub fn fmi2GetTypesPlatform<M: FmuModel>() -> *const c_char {
    c"default".as_ptr()
}

pub fn fmi2GetVersion<M: FmuModel>() -> *const c_char {
    c"2.0".as_ptr()
}

pub unsafe fn fmi2SetDebugLogging<M: FmuModel>(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n: size_t,
    categories: *const fmi2String,
) -> fmi2Status {
    call::<M>(c, "fmi2SetDebugLogging", allowed::SET_DEBUG_LOGGING, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let names = unsafe { slice(categories, n, "categories") }?;
        let mut list = Vec::with_capacity(names.len());
        for &p in names {
            if p.is_null() {
                return Err(Failure::Refused("a category name is a null pointer".into()));
            }
            // SAFETY: not null; FMI asks the master for NUL-terminated category names.
            list.push(unsafe { CStr::from_ptr(p) });
        }
        i.set_debug_logging(logging_on != FMI2_FALSE, &list)
    })
}

pub unsafe fn fmi2Instantiate<M: FmuModel>(
    instance_name: fmi2String,
    fmu_type: libc::c_int,
    guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let result = catch_unwind(AssertUnwindSafe(|| {
        // From here the model's tables may be built and used: they stay until this user (moved
        // into the instance, or dropped on failure) is gone.
        let user = User::enter();
        // SAFETY: null or the master's callback struct, valid for this call (FMI); copied, since
        // the standard lets the master free it after fmi2Instantiate returns.
        let callbacks = unsafe { functions.as_ref() }.copied();
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let name = unsafe { text(instance_name) }.unwrap_or("");
        let fail = |msg: &str| {
            if let Some(logger) = callbacks.and_then(|c| c.logger) {
                let m =
                    std::ffi::CString::new(format!("fmi2Instantiate: {msg}").replace('%', "%%"))
                        .unwrap_or_default();
                let n = std::ffi::CString::new(name).unwrap_or_default();
                let env = callbacks.map_or(std::ptr::null_mut(), |c| c.component_environment);
                // SAFETY: the master's logger, called with NUL-terminated strings that outlive
                // the call and no format arguments (every `%` escaped).
                unsafe {
                    logger(
                        env,
                        n.as_ptr(),
                        fmi2Error,
                        c"logStatusError".as_ptr(),
                        m.as_ptr(),
                    )
                };
            }
            std::ptr::null_mut()
        };
        if name.is_empty() {
            return fail("instanceName must be a non-empty string");
        }
        let interface = match fmu_type {
            FMI2_CO_SIMULATION => Interface::CoSimulation,
            FMI2_MODEL_EXCHANGE if M::MODEL_EXCHANGE => Interface::ModelExchange,
            FMI2_MODEL_EXCHANGE => {
                return fail("this FMU supports Co-Simulation only (fmuType = fmi2CoSimulation)")
            }
            _ => {
                return fail(&format!(
                    "fmuType = {fmu_type} is neither fmi2ModelExchange nor fmi2CoSimulation"
                ))
            }
        };
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let Some(guid) = (unsafe { text(guid) }) else {
            return fail("fmuGUID is a null pointer");
        };
        match Instance::<M>::with_interface(
            interface,
            name,
            guid,
            // SAFETY: the master's arguments of this call (see the helper's contract).
            unsafe { text(resource_location) },
            callbacks,
            logging_on != FMI2_FALSE,
        ) {
            Ok(inst) => {
                inst.log_event("instantiated");
                register(*inst, user)
                    .unwrap_or_else(|| fail("too many live instances in this process"))
            }
            Err(e) => fail(&e),
        }
    }));
    result.unwrap_or(std::ptr::null_mut())
}

/// Puts a new instance in [`INSTANCES`]; its handle is the master's fmi2Component.
fn register<M: FmuModel>(inst: Instance<M>, user: User) -> Option<fmi2Component> {
    let handle = INSTANCES.insert(Arc::new(Entry {
        name: inst.name().to_owned(),
        callbacks: inst.callbacks(),
        instance: Mutex::new(inst),
        _user: user,
    }))?;
    Some(handle.as_ptr())
}

/// Frees the layer's handle tables if they are empty (no live instance, no live state), and
/// tells whether both were: for the library's destructor at unload (docs/reliability.md,
/// Memory). Safe at any time: a table is released under its own lock, and only when empty.
pub fn release_handles() -> bool {
    let instances = INSTANCES.release();
    crate::instance::release_states() && instances
}

pub unsafe fn fmi2FreeInstance<M: FmuModel>(c: fmi2Component) {
    // A freed, foreign or random component is not a live instance: nothing to do.
    let Some(entry) = entry::<M>(c) else { return };
    let _ = catch_unwind(AssertUnwindSafe(move || {
        let Some(guard) = lock(&entry, "fmi2FreeInstance") else {
            return;
        };
        if guard
            .check_phase("fmi2FreeInstance", allowed::FREE_INSTANCE)
            .is_err()
        {
            return;
        }
        // From here every copy of the handle is dead; the instance (and with it its FMU
        // states) is dropped with the last reference, normally `entry` at the end of this.
        let registered = INSTANCES.remove(c.addr());
        drop(guard);
        drop(registered);
        drop(entry);
    }));
}

pub unsafe fn fmi2SetupExperiment<M: FmuModel>(
    c: fmi2Component,
    tolerance_defined: fmi2Boolean,
    tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    call::<M>(c, "fmi2SetupExperiment", allowed::SETUP_EXPERIMENT, |i| {
        i.setup_experiment(
            (tolerance_defined != FMI2_FALSE).then_some(tolerance),
            start_time,
            (stop_time_defined != FMI2_FALSE).then_some(stop_time),
        )
    })
}

pub unsafe fn fmi2EnterInitializationMode<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call::<M>(
        c,
        "fmi2EnterInitializationMode",
        allowed::ENTER_INITIALIZATION,
        |i| i.enter_initialization(),
    )
}

pub unsafe fn fmi2ExitInitializationMode<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call::<M>(
        c,
        "fmi2ExitInitializationMode",
        allowed::EXIT_INITIALIZATION,
        |i| i.exit_initialization(),
    )
}

pub unsafe fn fmi2Terminate<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call::<M>(c, "fmi2Terminate", allowed::TERMINATE, |i| i.terminate())
}

pub unsafe fn fmi2Reset<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call::<M>(c, "fmi2Reset", allowed::RESET, |i| i.reset())
}

pub unsafe fn fmi2GetReal<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *mut fmi2Real,
) -> fmi2Status {
    call::<M>(c, "fmi2GetReal", allowed::GET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, out) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice_mut(value, n, "value")
        }?);
        i.get(BaseType::Real, vrs, out, |v, m| match v {
            Value::Real { get, .. } => get(m),
            _ => unreachable!("Real vr maps to a Real variable"),
        })
    })
}

pub unsafe fn fmi2GetInteger<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *mut fmi2Integer,
) -> fmi2Status {
    call::<M>(c, "fmi2GetInteger", allowed::GET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, out) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice_mut(value, n, "value")
        }?);
        i.get(BaseType::Integer, vrs, out, |v, m| match v {
            Value::Integer { get, .. } | Value::Enumeration { get, .. } => get(m),
            _ => unreachable!("Integer vr maps to an Integer variable"),
        })
    })
}

pub unsafe fn fmi2GetBoolean<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    call::<M>(c, "fmi2GetBoolean", allowed::GET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, out) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice_mut(value, n, "value")
        }?);
        i.get(BaseType::Boolean, vrs, out, |v, m| match v {
            Value::Boolean { get, .. } => get(m) as fmi2Boolean,
            _ => unreachable!("Boolean vr maps to a Boolean variable"),
        })
    })
}

pub unsafe fn fmi2GetString<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *mut fmi2String,
) -> fmi2Status {
    call::<M>(c, "fmi2GetString", allowed::GET, |_| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, _) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice_mut(value, n, "value")
        }?);
        match vrs.first() {
            None => Ok(fmi2OK),
            Some(v) => Err(Failure::Refused(format!(
                "no String variable has value reference {v}"
            ))),
        }
    })
}

pub unsafe fn fmi2SetReal<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *const fmi2Real,
) -> fmi2Status {
    call::<M>(c, "fmi2SetReal", allowed::SET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, vals) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice(value, n, "value")
        }?);
        i.set(BaseType::Real, vrs, vals, |v, m, x| match v {
            Value::Real { set, .. } => set.as_ref().map(|s| s(m, x)),
            _ => None,
        })
    })
}

pub unsafe fn fmi2SetInteger<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *const fmi2Integer,
) -> fmi2Status {
    call::<M>(c, "fmi2SetInteger", allowed::SET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, vals) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice(value, n, "value")
        }?);
        i.set(BaseType::Integer, vrs, vals, |v, m, x| match v {
            Value::Integer { set, .. } | Value::Enumeration { set, .. } => {
                set.as_ref().map(|s| s(m, x))
            }
            _ => None,
        })
    })
}

pub unsafe fn fmi2SetBoolean<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *const fmi2Boolean,
) -> fmi2Status {
    call::<M>(c, "fmi2SetBoolean", allowed::SET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, vals) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice(value, n, "value")
        }?);
        i.set(BaseType::Boolean, vrs, vals, |v, m, x| match v {
            Value::Boolean { set, .. } => set.as_ref().map(|s| s(m, x != FMI2_FALSE)),
            _ => None,
        })
    })
}

pub unsafe fn fmi2SetString<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: size_t,
    value: *const fmi2String,
) -> fmi2Status {
    call::<M>(c, "fmi2SetString", allowed::SET, |_| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let (vrs, _) = (unsafe { slice(vr, n, "vr") }?, unsafe {
            slice(value, n, "value")
        }?);
        match vrs.first() {
            None => Ok(fmi2OK),
            Some(v) => Err(Failure::Refused(format!(
                "no String variable has value reference {v}"
            ))),
        }
    })
}

pub unsafe fn fmi2GetFMUstate<M: FmuModel>(
    c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    call::<M>(c, "fmi2GetFMUstate", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.get_state(unsafe { out_ptr(state, "FMUstate") }?)
    })
}

pub unsafe fn fmi2SetFMUstate<M: FmuModel>(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    call::<M>(c, "fmi2SetFMUstate", allowed::FMU_STATE, |i| {
        i.set_state(state)
    })
}

pub unsafe fn fmi2FreeFMUstate<M: FmuModel>(
    c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    call::<M>(c, "fmi2FreeFMUstate", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.free_state(unsafe { out_ptr(state, "FMUstate") }?)
    })
}

pub unsafe fn fmi2SerializedFMUstateSize<M: FmuModel>(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut size_t,
) -> fmi2Status {
    call::<M>(c, "fmi2SerializedFMUstateSize", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let out = unsafe { out_ptr(size, "size") }?;
        *out = i.serialize(state)?.len();
        Ok(fmi2OK)
    })
}

pub unsafe fn fmi2SerializeFMUstate<M: FmuModel>(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: size_t,
) -> fmi2Status {
    call::<M>(c, "fmi2SerializeFMUstate", allowed::FMU_STATE, |i| {
        let data = i.serialize(state)?;
        if size < data.len() {
            return Err(Failure::Refused(format!(
                "buffer of {size} bytes is smaller than the {} needed",
                data.len()
            )));
        }
        // SAFETY: the master's buffer of `size` >= data.len() bytes (see the helper's contract).
        let out = unsafe { slice_mut(bytes, data.len(), "serializedState") }?;
        for (o, b) in out.iter_mut().zip(&data) {
            *o = *b as fmi2Byte;
        }
        Ok(fmi2OK)
    })
}

pub unsafe fn fmi2DeSerializeFMUstate<M: FmuModel>(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: size_t,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    call::<M>(c, "fmi2DeSerializeFMUstate", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let data = unsafe { slice(bytes as *const u8, size, "serializedState") }?;
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.deserialize(data, unsafe { out_ptr(state, "FMUstate") }?)
    })
}

pub unsafe fn fmi2GetDirectionalDerivative<M: FmuModel>(
    c: fmi2Component,
    unknown: *const fmi2ValueReference,
    n_unknown: size_t,
    known: *const fmi2ValueReference,
    n_known: size_t,
    dv_known: *const fmi2Real,
    dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    call::<M>(
        c,
        "fmi2GetDirectionalDerivative",
        allowed::DIRECTIONAL_DERIVATIVE,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let (unknowns, knowns) = unsafe {
                (
                    slice(unknown, n_unknown, "vUnknown_ref")?,
                    slice(known, n_known, "vKnown_ref")?,
                )
            };
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let (seed, out) = unsafe {
                (
                    slice(dv_known, n_known, "dvKnown")?,
                    slice_mut(dv_unknown, n_unknown, "dvUnknown")?,
                )
            };
            i.directional_derivative(unknowns, knowns, seed, out)
        },
    )
}

pub unsafe fn fmi2SetRealInputDerivatives<M: FmuModel>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: size_t,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2SetRealInputDerivatives",
        Interface::CoSimulation,
        allowed::SET_INPUT_DERIVATIVES,
        |_| unsupported("fmi2SetRealInputDerivatives (canInterpolateInputs is false)"),
    )
}

pub unsafe fn fmi2GetRealOutputDerivatives<M: FmuModel>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: size_t,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetRealOutputDerivatives",
        Interface::CoSimulation,
        allowed::GET_OUTPUT_DERIVATIVES,
        |_| unsupported("fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)"),
    )
}

pub unsafe fn fmi2DoStep<M: FmuModel>(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _no_prior: fmi2Boolean,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2DoStep",
        Interface::CoSimulation,
        allowed::DO_STEP,
        |i| i.do_step(t, h),
    )
}

pub unsafe fn fmi2CancelStep<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2CancelStep",
        Interface::CoSimulation,
        allowed::CANCEL_STEP,
        |_| unsupported("fmi2CancelStep"),
    )
}

pub unsafe fn fmi2GetStatus<M: FmuModel>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetStatus",
        Interface::CoSimulation,
        allowed::GET_STATUS,
        |_| {
            match kind {
                // doStep is never pending: every step completes before it returns. The status is
                // written, never read: the master's memory may hold any bit pattern.
                DO_STEP_STATUS => {
                    // SAFETY: the master's arguments of this call (see the helper's contract).
                    unsafe { write_out(value, fmi2OK, "value") }?;
                    Ok(fmi2OK)
                }
                _ => Ok(fmi2Discard),
            }
        },
    )
}

pub unsafe fn fmi2GetRealStatus<M: FmuModel>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetRealStatus",
        Interface::CoSimulation,
        allowed::GET_STATUS,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let out = unsafe { out_ptr(value, "value") }?;
            match kind {
                // The model's time: after a discarded step, the point the model stayed at (a
                // model's discard leaves it consistent there, see StepError::Discard).
                LAST_SUCCESSFUL_TIME => {
                    *out = i.time();
                    Ok(fmi2OK)
                }
                _ => Ok(fmi2Discard),
            }
        },
    )
}

pub unsafe fn fmi2GetIntegerStatus<M: FmuModel>(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetIntegerStatus",
        Interface::CoSimulation,
        allowed::GET_STATUS,
        |_| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            unsafe { out_ptr(value, "value") }?;
            Ok(fmi2Discard)
        },
    )
}

pub unsafe fn fmi2GetBooleanStatus<M: FmuModel>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetBooleanStatus",
        Interface::CoSimulation,
        allowed::GET_STATUS,
        |_| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let out = unsafe { out_ptr(value, "value") }?;
            match kind {
                // The FMU never asks the master to stop.
                TERMINATED => {
                    *out = FMI2_FALSE;
                    Ok(fmi2OK)
                }
                _ => Ok(fmi2Discard),
            }
        },
    )
}

pub unsafe fn fmi2GetStringStatus<M: FmuModel>(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetStringStatus",
        Interface::CoSimulation,
        allowed::GET_STATUS,
        |_| {
            check_array(value, 1, "value")?;
            Ok(fmi2Discard)
        },
    )
}

// ----- Model Exchange only (FMI 2.0.4 §3.2.2).

pub unsafe fn fmi2EnterEventMode<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2EnterEventMode",
        Interface::ModelExchange,
        allowed::ENTER_EVENT_MODE,
        |i| i.enter_event_mode(),
    )
}

pub unsafe fn fmi2NewDiscreteStates<M: FmuModel>(
    c: fmi2Component,
    event_info: *mut fmi2EventInfo,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2NewDiscreteStates",
        Interface::ModelExchange,
        allowed::NEW_DISCRETE_STATES,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract); every
            // field is an integer or a double, valid for any bit pattern, and only written.
            let info = unsafe { out_ptr(event_info, "fmi2eventInfo") }?;
            i.new_discrete_states(info)
        },
    )
}

pub unsafe fn fmi2EnterContinuousTimeMode<M: FmuModel>(c: fmi2Component) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2EnterContinuousTimeMode",
        Interface::ModelExchange,
        allowed::ENTER_CONTINUOUS_TIME_MODE,
        |i| i.enter_continuous_time_mode(),
    )
}

pub unsafe fn fmi2CompletedIntegratorStep<M: FmuModel>(
    c: fmi2Component,
    _no_set_fmu_state_prior: fmi2Boolean,
    enter_event_mode: *mut fmi2Boolean,
    terminate_simulation: *mut fmi2Boolean,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2CompletedIntegratorStep",
        Interface::ModelExchange,
        allowed::COMPLETED_INTEGRATOR_STEP,
        |i| {
            // Both outputs are checked before the model observes anything.
            check_array(enter_event_mode, 1, "enterEventMode")?;
            check_array(terminate_simulation, 1, "terminateSimulation")?;
            let (event, terminate) = i.completed_integrator_step()?;
            let b = |x: bool| if x { FMI2_TRUE } else { FMI2_FALSE };
            // SAFETY: the master's arguments of this call (see the helper's contract).
            unsafe {
                write_out(enter_event_mode, b(event), "enterEventMode")?;
                write_out(terminate_simulation, b(terminate), "terminateSimulation")?;
            }
            Ok(fmi2OK)
        },
    )
}

pub unsafe fn fmi2SetTime<M: FmuModel>(c: fmi2Component, time: fmi2Real) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2SetTime",
        Interface::ModelExchange,
        allowed::SET_TIME,
        |i| i.set_time(time),
    )
}

pub unsafe fn fmi2SetContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x: *const fmi2Real,
    nx: size_t,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2SetContinuousStates",
        Interface::ModelExchange,
        allowed::SET_CONTINUOUS_STATES,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            i.set_continuous_states(unsafe { slice(x, nx, "x") }?)
        },
    )
}

pub unsafe fn fmi2GetDerivatives<M: FmuModel>(
    c: fmi2Component,
    derivatives: *mut fmi2Real,
    nx: size_t,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetDerivatives",
        Interface::ModelExchange,
        allowed::GET_DERIVATIVES,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            i.derivatives(unsafe { slice_mut(derivatives, nx, "derivatives") }?)
        },
    )
}

pub unsafe fn fmi2GetEventIndicators<M: FmuModel>(
    c: fmi2Component,
    event_indicators: *mut fmi2Real,
    ni: size_t,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetEventIndicators",
        Interface::ModelExchange,
        allowed::GET_EVENT_INDICATORS,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            i.event_indicators(unsafe { slice_mut(event_indicators, ni, "eventIndicators") }?)
        },
    )
}

pub unsafe fn fmi2GetContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x: *mut fmi2Real,
    nx: size_t,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetContinuousStates",
        Interface::ModelExchange,
        allowed::GET_CONTINUOUS_STATES,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            i.continuous_states(unsafe { slice_mut(x, nx, "x") }?)
        },
    )
}

pub unsafe fn fmi2GetNominalsOfContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x_nominal: *mut fmi2Real,
    nx: size_t,
) -> fmi2Status {
    call_only::<M>(
        c,
        "fmi2GetNominalsOfContinuousStates",
        Interface::ModelExchange,
        allowed::GET_NOMINALS,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            i.nominals(unsafe { slice_mut(x_nominal, nx, "x_nominal") }?)
        },
    )
}
