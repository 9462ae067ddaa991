//! Every function of FMI 3.0's fmi3FunctionTypes.h, generic over the model;
//! [`crate::export_fmi3!`] exports them with their standard names for the one model a binary
//! carries. Co-Simulation is provided, and Model Exchange for a model that provides it
//! (`FmuModel::MODEL_EXCHANGE`; else its instantiation answers NULL); Scheduled Execution
//! instantiation answers NULL, and the functions of interfaces and types the FMU does not have answer
//! fmi3Error with a log message (a get or set of a type the table does not have accepts
//! nValueReferences = 0 and refuses any value reference). Every function checks its pointers
//! and its state before anything else, and no panic crosses the boundary: a caught panic
//! answers fmi3Fatal.
//!
//! An fmi3Instance is a handle of [`INSTANCES`] (the `handles` crate: a slot index and its
//! generation, never an address; a tag of its own, so an fmi2Component is foreign here), looked
//! up before anything else: a freed, foreign or random instance, or one whose slot a later
//! instance reuses, answers fmi3Error and touches nothing (no callback can be trusted then, so
//! nothing is logged). A live instance is taken by `try_lock`: a concurrent or re-entrant call
//! on it (a logger that calls back into the FMU) answers fmi3Error with a log message instead of
//! waiting for ever. Docs: docs/reliability.md, Handles.

#![allow(non_snake_case)]
#![allow(clippy::missing_safety_doc)]
#![allow(clippy::too_many_arguments)]

use std::any::Any;
use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex, MutexGuard};

use handles::unload::User;
use handles::Registry;

use libc::size_t;

use fmi2::Value;

use crate::instance::{allowed, log_to, refused, Failure, Instance, Interface, Outcome};
use crate::layout::Fmi3Type;
use crate::types::*;
use crate::Fmi3Model;

use fmi3Status::*;

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

/// What the registry holds for one instance: the instance behind its own lock, and a copy of
/// what it takes to tell the master, without that lock, that the instance is busy.
struct Entry<M: Fmi3Model> {
    name: String,
    logger: fmi3LogMessageCallback,
    environment: fmi3InstanceEnvironment,
    instance: Mutex<Instance<M>>,
    /// Keeps the model's process-wide tables while the instance lives (docs/reliability.md,
    /// Memory): the library frees them at unload only when no instance holds one.
    _user: User,
}

// SAFETY: Instance<M> is Send (see there) and behind a Mutex; `name` is plain data; the logger
// and environment are the master's pointers, only ever passed to the master's logger (from the
// thread the master calls from), never dereferenced here.
unsafe impl<M: Fmi3Model> Send for Entry<M> {}
// SAFETY: as for Send: shared access reads `name` and copies the two pointers only.
unsafe impl<M: Fmi3Model> Sync for Entry<M> {}

/// Every live instance of this layer, of every model: an `Entry<M>` behind `dyn Any`, so that
/// a handle of another model's instance fails the downcast like any foreign value.
static INSTANCES: Registry<Arc<dyn Any + Send + Sync>> = Registry::new(3);

/// The live instance of model M an fmi3Instance names, if any (nothing is dereferenced).
fn entry<M: Fmi3Model>(c: fmi3Instance) -> Option<Arc<Entry<M>>> {
    INSTANCES.get_ptr(c)?.downcast::<Entry<M>>().ok()
}

/// The instance's lock, or None (logged: fmi3Error) while another call holds it: a concurrent
/// call from another thread, or a re-entrant one from a callback of this thread.
fn lock<'a, M: Fmi3Model>(
    entry: &'a Entry<M>,
    function: &str,
) -> Option<MutexGuard<'a, Instance<M>>> {
    handles::lock_or_report(&entry.instance, || {
        log_to(
            entry.logger,
            entry.environment,
            &entry.name,
            fmi3Error,
            "logStatusError",
            &handles::busy(function),
        )
    })
}

/// Runs `f` on a registered instance and tells what it returns; None if `c` names no live
/// instance of model M or the instance is busy. For tests and hosts that link the layer.
pub fn with_instance<M: Fmi3Model, R>(
    c: fmi3Instance,
    f: impl FnOnce(&Instance<M>) -> R,
) -> Option<R> {
    let entry = entry::<M>(c)?;
    let guard = lock(&entry, "with_instance")?;
    Some(f(&guard))
}

/// Puts a new instance in [`INSTANCES`]; its handle is the master's fmi3Instance.
fn register<M: Fmi3Model>(inst: Instance<M>, user: User) -> Option<fmi3Instance> {
    let (logger, environment) = inst.logger();
    let handle = INSTANCES.insert(Arc::new(Entry {
        name: inst.name().to_owned(),
        logger,
        environment,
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

/// Runs `f` on a checked instance in an allowed state, catching any panic.
fn call<M: Fmi3Model>(
    c: fmi3Instance,
    function: &str,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Outcome,
) -> fmi3Status {
    let Some(entry) = entry::<M>(c) else {
        return fmi3Error;
    };
    let Some(mut guard) = lock(&entry, function) else {
        return fmi3Error;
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

/// Runs `f` on a checked instance of `interface` in a state of `mask`: the interface is checked
/// first, so that a function of the other interface is refused as such.
fn call_on<M: Fmi3Model>(
    c: fmi3Instance,
    function: &str,
    interface: Interface,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Outcome,
) -> fmi3Status {
    call::<M>(c, function, allowed::ANY, |i| {
        i.check_interface(function, interface)?;
        i.check_phase(function, mask)?;
        f(i)
    })
}

/// Checks a master's array argument: null, misaligned or impossibly long is refused.
fn check_array<T>(ptr: *const T, n: size_t, what: &str) -> Result<(), Failure> {
    if ptr.is_null() {
        refused(format!("{what} is a null pointer"))
    } else if !ptr.is_aligned() {
        refused(format!("{what} is not aligned"))
    } else if n
        .checked_mul(std::mem::size_of::<T>())
        .is_none_or(|b| b > isize::MAX as usize)
    {
        refused(format!("{what} has an impossible length {n}"))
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

/// A master's output array of a type valid for any bit pattern.
///
/// # Safety
/// As [`slice`], for n writable elements that nothing else references during the call.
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
/// As [`slice_mut`] for one element.
unsafe fn out_ptr<'a, T: Copy>(ptr: *mut T, what: &str) -> Result<&'a mut T, Failure> {
    check_array(ptr, 1, what)?;
    // SAFETY: not null and aligned (checked); the caller guarantees one writable element, and T
    // is valid for any bit pattern.
    Ok(unsafe { &mut *ptr })
}

/// A master's C string, `None` for null or non-UTF-8.
///
/// # Safety
/// A non-null pointer must be a NUL-terminated string valid for the call.
unsafe fn text<'a>(s: fmi3String) -> Option<&'a str> {
    if s.is_null() {
        None
    } else {
        // SAFETY: not null; the caller guarantees a NUL-terminated string.
        unsafe { CStr::from_ptr(s) }.to_str().ok()
    }
}

fn unsupported(what: &str) -> Outcome {
    refused(format!("{what} is not supported by this FMU"))
}

pub fn fmi3GetVersion<M: Fmi3Model>() -> *const c_char {
    c"3.0".as_ptr()
}

pub unsafe fn fmi3SetDebugLogging<M: Fmi3Model>(
    c: fmi3Instance,
    logging_on: fmi3Boolean,
    n: size_t,
    categories: *const fmi3String,
) -> fmi3Status {
    call::<M>(c, "fmi3SetDebugLogging", allowed::SET_DEBUG_LOGGING, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let names = unsafe { slice(categories, n, "categories") }?;
        let mut list = Vec::with_capacity(names.len());
        for &p in names {
            if p.is_null() {
                return refused("a category name is a null pointer");
            }
            // SAFETY: not null; FMI asks the master for NUL-terminated category names.
            list.push(unsafe { CStr::from_ptr(p) });
        }
        i.set_debug_logging(logging_on != FMI3_FALSE, &list)
    })
}

/// Logs a failed instantiation through the master's logger (there is no instance yet).
fn instantiation_failed(
    logger: fmi3LogMessageCallback,
    environment: fmi3InstanceEnvironment,
    function: &str,
    name: &str,
    msg: &str,
) -> fmi3Instance {
    if let Some(logger) = logger {
        let m = std::ffi::CString::new(format!("{name}: {function}: {msg}").replace('\0', " "))
            .unwrap_or_default();
        // SAFETY: the master's logger, called with NUL-terminated strings that outlive the call.
        unsafe {
            logger(
                environment,
                fmi3Error,
                c"logStatusError".as_ptr(),
                m.as_ptr(),
            )
        };
    }
    std::ptr::null_mut()
}

pub unsafe fn fmi3InstantiateModelExchange<M: Fmi3Model>(
    instance_name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    _visible: fmi3Boolean,
    logging_on: fmi3Boolean,
    environment: fmi3InstanceEnvironment,
    logger: fmi3LogMessageCallback,
) -> fmi3Instance {
    const F: &str = "fmi3InstantiateModelExchange";
    catch_unwind(AssertUnwindSafe(|| {
        // From here the model's tables may be built and used: they stay until this user (moved
        // into the instance, or dropped on failure) is gone.
        let user = User::enter();
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let name = unsafe { text(instance_name) }.unwrap_or("");
        let fail = |msg: &str| instantiation_failed(logger, environment, F, name, msg);
        if !M::MODEL_EXCHANGE {
            return fail(
                "this FMU provides FMI 3.0 Co-Simulation only (no <ModelExchange> element)",
            );
        }
        if name.is_empty() {
            return fail("instanceName must be a non-empty string");
        }
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let Some(token) = (unsafe { text(token) }) else {
            return fail("instantiationToken is a null pointer");
        };
        match Instance::<M>::new(
            name,
            token,
            // SAFETY: the master's arguments of this call (see the helper's contract).
            unsafe { text(resource_path) },
            environment,
            logger,
            logging_on != FMI3_FALSE,
            Interface::ModelExchange,
        ) {
            Ok(inst) => {
                inst.log_event("instantiated (FMI 3.0 Model Exchange)");
                register(*inst, user)
                    .unwrap_or_else(|| fail("too many live instances in this process"))
            }
            Err(e) => fail(&e),
        }
    }))
    .unwrap_or(std::ptr::null_mut())
}

pub unsafe fn fmi3InstantiateScheduledExecution<M: Fmi3Model>(
    instance_name: fmi3String,
    _token: fmi3String,
    _resource_path: fmi3String,
    _visible: fmi3Boolean,
    _logging_on: fmi3Boolean,
    environment: fmi3InstanceEnvironment,
    logger: fmi3LogMessageCallback,
    _clock_update: fmi3ClockUpdateCallback,
    _lock: fmi3LockPreemptionCallback,
    _unlock: fmi3UnlockPreemptionCallback,
) -> fmi3Instance {
    catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let name = unsafe { text(instance_name) }.unwrap_or("");
        instantiation_failed(
            logger,
            environment,
            "fmi3InstantiateScheduledExecution",
            name,
            "this FMU provides FMI 3.0 Co-Simulation only (no <ScheduledExecution> element)",
        )
    }))
    .unwrap_or(std::ptr::null_mut())
}

pub unsafe fn fmi3InstantiateCoSimulation<M: Fmi3Model>(
    instance_name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    _visible: fmi3Boolean,
    logging_on: fmi3Boolean,
    event_mode_used: fmi3Boolean,
    _early_return_allowed: fmi3Boolean,
    _required_intermediate: *const fmi3ValueReference,
    n_required_intermediate: size_t,
    environment: fmi3InstanceEnvironment,
    logger: fmi3LogMessageCallback,
    _intermediate_update: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    const F: &str = "fmi3InstantiateCoSimulation";
    catch_unwind(AssertUnwindSafe(|| {
        // From here the model's tables may be built and used: they stay until this user (moved
        // into the instance, or dropped on failure) is gone.
        let user = User::enter();
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let name = unsafe { text(instance_name) }.unwrap_or("");
        let fail = |msg: &str| instantiation_failed(logger, environment, F, name, msg);
        if name.is_empty() {
            return fail("instanceName must be a non-empty string");
        }
        if event_mode_used != FMI3_FALSE {
            return fail(
                "eventModeUsed = true, but this FMU has no event mode (hasEventMode=\"false\")",
            );
        }
        if n_required_intermediate != 0 {
            return fail(
                "requiredIntermediateVariables given, but this FMU provides no intermediate update",
            );
        }
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let Some(token) = (unsafe { text(token) }) else {
            return fail("instantiationToken is a null pointer");
        };
        // earlyReturnAllowed needs nothing: this FMU never returns early from fmi3DoStep.
        match Instance::<M>::new(
            name,
            token,
            // SAFETY: the master's arguments of this call (see the helper's contract).
            unsafe { text(resource_path) },
            environment,
            logger,
            logging_on != FMI3_FALSE,
            Interface::CoSimulation,
        ) {
            Ok(inst) => {
                inst.log_event("instantiated (FMI 3.0 Co-Simulation)");
                register(*inst, user)
                    .unwrap_or_else(|| fail("too many live instances in this process"))
            }
            Err(e) => fail(&e),
        }
    }))
    .unwrap_or(std::ptr::null_mut())
}

pub unsafe fn fmi3FreeInstance<M: Fmi3Model>(c: fmi3Instance) {
    // A freed, foreign or random instance is not a live instance: nothing to do.
    let Some(entry) = entry::<M>(c) else { return };
    let _ = catch_unwind(AssertUnwindSafe(move || {
        let Some(guard) = lock(&entry, "fmi3FreeInstance") else {
            return;
        };
        // From here every copy of the handle is dead; the instance (and with it its FMU
        // states) is dropped with the last reference, normally `entry` at the end of this.
        let registered = INSTANCES.remove(c.addr());
        drop(guard);
        drop(registered);
        drop(entry);
    }));
}

pub unsafe fn fmi3EnterInitializationMode<M: Fmi3Model>(
    c: fmi3Instance,
    tolerance_defined: fmi3Boolean,
    tolerance: fmi3Float64,
    start_time: fmi3Float64,
    stop_time_defined: fmi3Boolean,
    stop_time: fmi3Float64,
) -> fmi3Status {
    call::<M>(
        c,
        "fmi3EnterInitializationMode",
        allowed::ENTER_INITIALIZATION,
        |i| {
            i.enter_initialization(
                (tolerance_defined != FMI3_FALSE).then_some(tolerance),
                start_time,
                (stop_time_defined != FMI3_FALSE).then_some(stop_time),
            )
        },
    )
}

pub unsafe fn fmi3ExitInitializationMode<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
    call::<M>(
        c,
        "fmi3ExitInitializationMode",
        allowed::EXIT_INITIALIZATION,
        |i| i.exit_initialization(),
    )
}

/// Model Exchange: into event mode. Co-Simulation: refused (hasEventMode is false).
pub unsafe fn fmi3EnterEventMode<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
    const F: &str = "fmi3EnterEventMode";
    call::<M>(c, F, allowed::ANY, |i| {
        if i.interface() == Interface::CoSimulation {
            return unsupported("fmi3EnterEventMode (hasEventMode is false)");
        }
        i.check_phase(F, allowed::ENTER_EVENT_MODE)?;
        i.enter_event_mode()
    })
}

pub unsafe fn fmi3Terminate<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
    call::<M>(c, "fmi3Terminate", allowed::TERMINATE, |i| i.terminate())
}

pub unsafe fn fmi3Reset<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
    call::<M>(c, "fmi3Reset", allowed::RESET, |i| i.reset())
}

/// fmi3Get of a type the table has.
///
/// # Safety
/// The master's arguments of an fmi3Get call.
unsafe fn get_values<M: Fmi3Model, T: Copy>(
    c: fmi3Instance,
    function: &str,
    ty: Fmi3Type,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *mut T,
    n_values: size_t,
    time: impl Fn(f64) -> T,
    read: impl Fn(&Value<M>, &M) -> Result<T, String>,
) -> fmi3Status {
    call::<M>(c, function, allowed::GET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let vrs = unsafe { slice(vr, n, "valueReferences") }?;
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let out = unsafe { slice_mut(values, n_values, "values") }?;
        i.get(ty, vrs, out, time, read)
    })
}

/// fmi3Set of a type the table has.
///
/// # Safety
/// The master's arguments of an fmi3Set call.
unsafe fn set_values<M: Fmi3Model, T: Copy + std::fmt::Debug>(
    c: fmi3Instance,
    function: &str,
    ty: Fmi3Type,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *const T,
    n_values: size_t,
    write: impl Fn(&Value<M>, &mut M, T) -> Option<Result<(), String>>,
) -> fmi3Status {
    call::<M>(c, function, allowed::SET, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let vrs = unsafe { slice(vr, n, "valueReferences") }?;
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let vals = unsafe { slice(values, n_values, "values") }?;
        i.set(ty, vrs, vals, write)
    })
}

/// A get or set of a type no variable of the table has: nothing to do for no value reference,
/// any value reference refused.
///
/// # Safety
/// The master's arguments of the call.
unsafe fn no_such_type<M: Fmi3Model>(
    c: fmi3Instance,
    function: &str,
    mask: u32,
    type_name: &str,
    vr: *const fmi3ValueReference,
    n: size_t,
) -> fmi3Status {
    call::<M>(c, function, mask, |_| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let vrs = unsafe { slice(vr, n, "valueReferences") }?;
        match vrs.first() {
            None => Ok(fmi3OK),
            Some(v) => refused(format!("no {type_name} variable has value reference {v}")),
        }
    })
}

pub unsafe fn fmi3GetFloat64<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *mut fmi3Float64,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        get_values::<M, f64>(
            c,
            "fmi3GetFloat64",
            Fmi3Type::Float64,
            vr,
            n,
            values,
            n_values,
            |t| t,
            |v, m| match v {
                Value::Real { get, .. } => Ok(get(m)),
                _ => Err("not a Float64".into()),
            },
        )
    }
}

pub unsafe fn fmi3SetFloat64<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *const fmi3Float64,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        set_values::<M, f64>(
            c,
            "fmi3SetFloat64",
            Fmi3Type::Float64,
            vr,
            n,
            values,
            n_values,
            |v, m, x| match v {
                Value::Real { set, .. } => set.as_ref().map(|s| s(m, x)),
                _ => None,
            },
        )
    }
}

pub unsafe fn fmi3GetInt32<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *mut fmi3Int32,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        get_values::<M, i32>(
            c,
            "fmi3GetInt32",
            Fmi3Type::Int32,
            vr,
            n,
            values,
            n_values,
            |_| 0,
            |v, m| match v {
                Value::Integer { get, .. } => Ok(get(m)),
                _ => Err("not an Int32".into()),
            },
        )
    }
}

pub unsafe fn fmi3SetInt32<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *const fmi3Int32,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        set_values::<M, i32>(
            c,
            "fmi3SetInt32",
            Fmi3Type::Int32,
            vr,
            n,
            values,
            n_values,
            |v, m, x| match v {
                Value::Integer { set, .. } => set.as_ref().map(|s| s(m, x)),
                _ => None,
            },
        )
    }
}

/// Enumerations are Int64 in FMI 3.
pub unsafe fn fmi3GetInt64<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *mut fmi3Int64,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        get_values::<M, i64>(
            c,
            "fmi3GetInt64",
            Fmi3Type::Int64,
            vr,
            n,
            values,
            n_values,
            |_| 0,
            |v, m| match v {
                Value::Enumeration { get, .. } => Ok(i64::from(get(m))),
                _ => Err("not an Enumeration".into()),
            },
        )
    }
}

pub unsafe fn fmi3SetInt64<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *const fmi3Int64,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        set_values::<M, i64>(
            c,
            "fmi3SetInt64",
            Fmi3Type::Int64,
            vr,
            n,
            values,
            n_values,
            |v, m, x| match v {
                Value::Enumeration { set, .. } => set.as_ref().map(|s| match i32::try_from(x) {
                    Ok(code) => s(m, code),
                    Err(_) => Err(format!("{x} is not an item of the enumeration")),
                }),
                _ => None,
            },
        )
    }
}

pub unsafe fn fmi3GetBoolean<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *mut fmi3Boolean,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        get_values::<M, u8>(
            c,
            "fmi3GetBoolean",
            Fmi3Type::Boolean,
            vr,
            n,
            values,
            n_values,
            |_| FMI3_FALSE,
            |v, m| match v {
                Value::Boolean { get, .. } => Ok(u8::from(get(m))),
                _ => Err("not a Boolean".into()),
            },
        )
    }
}

pub unsafe fn fmi3SetBoolean<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    values: *const fmi3Boolean,
    n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        set_values::<M, u8>(
            c,
            "fmi3SetBoolean",
            Fmi3Type::Boolean,
            vr,
            n,
            values,
            n_values,
            |v, m, x| match v {
                Value::Boolean { set, .. } => set.as_ref().map(|s| s(m, x != FMI3_FALSE)),
                _ => None,
            },
        )
    }
}

/// The fmi3Get and fmi3Set functions of the types no table variable has.
macro_rules! absent_types {
    ($($get:ident $set:ident $t:ty, $name:literal;)*) => {$(
        pub unsafe fn $get<M: Fmi3Model>(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            n: size_t,
            _values: *mut $t,
            _n_values: size_t,
        ) -> fmi3Status {
            // SAFETY: the master's arguments, passed on.
            unsafe { no_such_type::<M>(c, stringify!($get), allowed::GET, $name, vr, n) }
        }

        pub unsafe fn $set<M: Fmi3Model>(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            n: size_t,
            _values: *const $t,
            _n_values: size_t,
        ) -> fmi3Status {
            // SAFETY: the master's arguments, passed on.
            unsafe { no_such_type::<M>(c, stringify!($set), allowed::SET, $name, vr, n) }
        }
    )*};
}

absent_types! {
    fmi3GetFloat32 fmi3SetFloat32 fmi3Float32, "Float32";
    fmi3GetInt8 fmi3SetInt8 fmi3Int8, "Int8";
    fmi3GetUInt8 fmi3SetUInt8 fmi3UInt8, "UInt8";
    fmi3GetInt16 fmi3SetInt16 fmi3Int16, "Int16";
    fmi3GetUInt16 fmi3SetUInt16 fmi3UInt16, "UInt16";
    fmi3GetUInt32 fmi3SetUInt32 fmi3UInt32, "UInt32";
    fmi3GetUInt64 fmi3SetUInt64 fmi3UInt64, "UInt64";
    fmi3GetString fmi3SetString fmi3String, "String";
}

pub unsafe fn fmi3GetBinary<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    _value_sizes: *mut size_t,
    _values: *mut fmi3Binary,
    _n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe { no_such_type::<M>(c, "fmi3GetBinary", allowed::GET, "Binary", vr, n) }
}

pub unsafe fn fmi3SetBinary<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    _value_sizes: *const size_t,
    _values: *const fmi3Binary,
    _n_values: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe { no_such_type::<M>(c, "fmi3SetBinary", allowed::SET, "Binary", vr, n) }
}

pub unsafe fn fmi3GetClock<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    _values: *mut fmi3Clock,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe { no_such_type::<M>(c, "fmi3GetClock", allowed::GET, "Clock", vr, n) }
}

pub unsafe fn fmi3SetClock<M: Fmi3Model>(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: size_t,
    _values: *const fmi3Clock,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe { no_such_type::<M>(c, "fmi3SetClock", allowed::SET, "Clock", vr, n) }
}

pub unsafe fn fmi3GetNumberOfVariableDependencies<M: Fmi3Model>(
    c: fmi3Instance,
    _vr: fmi3ValueReference,
    _n: *mut size_t,
) -> fmi3Status {
    call::<M>(
        c,
        "fmi3GetNumberOfVariableDependencies",
        allowed::DEPENDENCIES,
        |_| {
            unsupported(
                "fmi3GetNumberOfVariableDependencies (providesPerElementDependencies is false; \
                 the dependencies are in <ModelStructure>)",
            )
        },
    )
}

pub unsafe fn fmi3GetVariableDependencies<M: Fmi3Model>(
    c: fmi3Instance,
    _dependent: fmi3ValueReference,
    _element_indices_of_dependent: *mut size_t,
    _independents: *mut fmi3ValueReference,
    _element_indices_of_independents: *mut size_t,
    _kinds: *mut fmi3DependencyKind,
    _n: size_t,
) -> fmi3Status {
    call::<M>(
        c,
        "fmi3GetVariableDependencies",
        allowed::DEPENDENCIES,
        |_| {
            unsupported(
                "fmi3GetVariableDependencies (providesPerElementDependencies is false; the \
                 dependencies are in <ModelStructure>)",
            )
        },
    )
}

pub unsafe fn fmi3GetFMUState<M: Fmi3Model>(
    c: fmi3Instance,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    call::<M>(c, "fmi3GetFMUState", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.get_state(unsafe { out_ptr(state, "FMUState") }?)
    })
}

pub unsafe fn fmi3SetFMUState<M: Fmi3Model>(c: fmi3Instance, state: fmi3FMUState) -> fmi3Status {
    call::<M>(c, "fmi3SetFMUState", allowed::FMU_STATE, |i| {
        i.set_state(state)
    })
}

pub unsafe fn fmi3FreeFMUState<M: Fmi3Model>(
    c: fmi3Instance,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    call::<M>(c, "fmi3FreeFMUState", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.free_state(unsafe { out_ptr(state, "FMUState") }?)
    })
}

pub unsafe fn fmi3SerializedFMUStateSize<M: Fmi3Model>(
    c: fmi3Instance,
    state: fmi3FMUState,
    size: *mut size_t,
) -> fmi3Status {
    call::<M>(c, "fmi3SerializedFMUStateSize", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let out = unsafe { out_ptr(size, "size") }?;
        *out = i.serialize(state)?.len();
        Ok(fmi3OK)
    })
}

pub unsafe fn fmi3SerializeFMUState<M: Fmi3Model>(
    c: fmi3Instance,
    state: fmi3FMUState,
    bytes: *mut fmi3Byte,
    size: size_t,
) -> fmi3Status {
    call::<M>(c, "fmi3SerializeFMUState", allowed::FMU_STATE, |i| {
        let data = i.serialize(state)?;
        if size < data.len() {
            return refused(format!(
                "buffer of {size} bytes is smaller than the {} needed",
                data.len()
            ));
        }
        // SAFETY: the master's buffer of `size` >= data.len() bytes (see the helper's contract).
        let out = unsafe { slice_mut(bytes, data.len(), "serializedState") }?;
        out.copy_from_slice(&data);
        Ok(fmi3OK)
    })
}

pub unsafe fn fmi3DeserializeFMUState<M: Fmi3Model>(
    c: fmi3Instance,
    bytes: *const fmi3Byte,
    size: size_t,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    call::<M>(c, "fmi3DeserializeFMUState", allowed::FMU_STATE, |i| {
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let data = unsafe { slice(bytes, size, "serializedState") }?;
        // SAFETY: the master's arguments of this call (see the helper's contract).
        i.deserialize(data, unsafe { out_ptr(state, "FMUState") }?)
    })
}

/// fmi3GetDirectionalDerivative and fmi3GetAdjointDerivative: through the model's
/// [`fmi2::FmuModel::directional_derivative`] when it provides it
/// ([`fmi2::FmuModel::PROVIDES_DIRECTIONAL_DERIVATIVE`]), else refused.
///
/// # Safety
/// The master's arguments of the call.
unsafe fn derivative<M: Fmi3Model>(
    c: fmi3Instance,
    adjoint: bool,
    unknowns: *const fmi3ValueReference,
    n_unknowns: size_t,
    knowns: *const fmi3ValueReference,
    n_knowns: size_t,
    seed: *const fmi3Float64,
    n_seed: size_t,
    sensitivity: *mut fmi3Float64,
    n_sensitivity: size_t,
) -> fmi3Status {
    let provided = M::PROVIDES_DIRECTIONAL_DERIVATIVE;
    let (function, why) = if adjoint {
        (
            "fmi3GetAdjointDerivative",
            "fmi3GetAdjointDerivative (providesAdjointDerivatives is false)",
        )
    } else {
        (
            "fmi3GetDirectionalDerivative",
            "fmi3GetDirectionalDerivative (providesDirectionalDerivatives is false)",
        )
    };
    call::<M>(c, function, allowed::DERIVATIVES, |i| {
        if !provided {
            return unsupported(why);
        }
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let u = unsafe { slice(unknowns, n_unknowns, "unknowns") }?;
        // SAFETY: as above.
        let k = unsafe { slice(knowns, n_knowns, "knowns") }?;
        // SAFETY: as above.
        let s = unsafe { slice(seed, n_seed, "seed") }?;
        // SAFETY: as above.
        let out = unsafe { slice_mut(sensitivity, n_sensitivity, "sensitivity") }?;
        i.derivative(adjoint, u, k, s, out)
    })
}

pub unsafe fn fmi3GetDirectionalDerivative<M: Fmi3Model>(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    n_unknowns: size_t,
    knowns: *const fmi3ValueReference,
    n_knowns: size_t,
    seed: *const fmi3Float64,
    n_seed: size_t,
    sensitivity: *mut fmi3Float64,
    n_sensitivity: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        derivative::<M>(
            c,
            false,
            unknowns,
            n_unknowns,
            knowns,
            n_knowns,
            seed,
            n_seed,
            sensitivity,
            n_sensitivity,
        )
    }
}

pub unsafe fn fmi3GetAdjointDerivative<M: Fmi3Model>(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    n_unknowns: size_t,
    knowns: *const fmi3ValueReference,
    n_knowns: size_t,
    seed: *const fmi3Float64,
    n_seed: size_t,
    sensitivity: *mut fmi3Float64,
    n_sensitivity: size_t,
) -> fmi3Status {
    // SAFETY: the master's arguments, passed on.
    unsafe {
        derivative::<M>(
            c,
            true,
            unknowns,
            n_unknowns,
            knowns,
            n_knowns,
            seed,
            n_seed,
            sensitivity,
            n_sensitivity,
        )
    }
}

/// The functions with no argument beyond the instance that this FMU does not support.
macro_rules! unsupported_plain {
    ($($name:ident, $why:literal;)*) => {$(
        pub unsafe fn $name<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
            call::<M>(c, stringify!($name), allowed::ANY, |_| {
                unsupported(concat!(stringify!($name), " (", $why, ")"))
            })
        }
    )*};
}

unsupported_plain! {
    fmi3EnterConfigurationMode, "the FMU has no structural parameters";
    fmi3ExitConfigurationMode, "the FMU has no structural parameters";
    fmi3EvaluateDiscreteStates, "providesEvaluateDiscreteStates is false";
    fmi3EnterStepMode, "hasEventMode is false: after initialization the FMU is in step mode";
}

/// The clock interval and shift functions: the FMU has no clocks.
macro_rules! no_clocks {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        pub unsafe fn $name<M: Fmi3Model>(
            c: fmi3Instance,
            _vr: *const fmi3ValueReference,
            n: size_t,
            $($arg: $ty),*
        ) -> fmi3Status {
            $(let _ = $arg;)*
            // SAFETY: the master's arguments, passed on.
            unsafe { no_such_type::<M>(c, stringify!($name), allowed::ANY, "Clock", _vr, n) }
        }
    )*};
}

no_clocks! {
    fmi3GetIntervalDecimal(intervals: *mut fmi3Float64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetIntervalFraction(counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetShiftDecimal(shifts: *mut fmi3Float64);
    fmi3GetShiftFraction(counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64);
    fmi3SetIntervalDecimal(intervals: *const fmi3Float64);
    fmi3SetIntervalFraction(counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
    fmi3SetShiftDecimal(shifts: *const fmi3Float64);
    fmi3SetShiftFraction(counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
}

/// Model Exchange: the event iteration at the current time, through `FmuModel::event_update`
/// (one update is final: discreteStatesNeedUpdate = false). Co-Simulation: refused (hasEventMode
/// is false). Every output pointer is checked before the model is asked.
pub unsafe fn fmi3UpdateDiscreteStates<M: Fmi3Model>(
    c: fmi3Instance,
    discrete_states_need_update: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    nominals_changed: *mut fmi3Boolean,
    values_changed: *mut fmi3Boolean,
    next_event_time_defined: *mut fmi3Boolean,
    next_event_time: *mut fmi3Float64,
) -> fmi3Status {
    const F: &str = "fmi3UpdateDiscreteStates";
    call::<M>(c, F, allowed::ANY, |i| {
        if i.interface() == Interface::CoSimulation {
            return unsupported("fmi3UpdateDiscreteStates (hasEventMode is false)");
        }
        i.check_phase(F, allowed::UPDATE_DISCRETE_STATES)?;
        // SAFETY: the master's arguments of this call (see the helper's contract).
        let need = unsafe { out_ptr(discrete_states_need_update, "discreteStatesNeedUpdate") }?;
        // SAFETY: as above.
        let terminate = unsafe { out_ptr(terminate_simulation, "terminateSimulation") }?;
        // SAFETY: as above.
        let nominals = unsafe { out_ptr(nominals_changed, "nominalsOfContinuousStatesChanged") }?;
        // SAFETY: as above.
        let values = unsafe { out_ptr(values_changed, "valuesOfContinuousStatesChanged") }?;
        // SAFETY: as above.
        let defined = unsafe { out_ptr(next_event_time_defined, "nextEventTimeDefined") }?;
        // SAFETY: as above.
        let next = unsafe { out_ptr(next_event_time, "nextEventTime") }?;
        let u = i.update_discrete_states()?;
        let b = |x: bool| if x { FMI3_TRUE } else { FMI3_FALSE };
        *need = FMI3_FALSE;
        *terminate = b(u.terminate);
        *nominals = b(u.nominals_changed);
        *values = b(u.values_changed);
        *defined = b(u.next_time_event.is_some());
        *next = u.next_time_event.unwrap_or(0.0);
        Ok(fmi3OK)
    })
}

pub unsafe fn fmi3EnterContinuousTimeMode<M: Fmi3Model>(c: fmi3Instance) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3EnterContinuousTimeMode",
        Interface::ModelExchange,
        allowed::ENTER_CONTINUOUS_TIME_MODE,
        |i| i.enter_continuous_time_mode(),
    )
}

pub unsafe fn fmi3CompletedIntegratorStep<M: Fmi3Model>(
    c: fmi3Instance,
    _no_set_prior: fmi3Boolean,
    enter_event_mode: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3CompletedIntegratorStep",
        Interface::ModelExchange,
        allowed::COMPLETED_INTEGRATOR_STEP,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let event = unsafe { out_ptr(enter_event_mode, "enterEventMode") }?;
            // SAFETY: as above.
            let terminate = unsafe { out_ptr(terminate_simulation, "terminateSimulation") }?;
            let (e, t) = i.completed_integrator_step()?;
            *event = u8::from(e);
            *terminate = u8::from(t);
            Ok(fmi3OK)
        },
    )
}

pub unsafe fn fmi3SetTime<M: Fmi3Model>(c: fmi3Instance, time: fmi3Float64) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3SetTime",
        Interface::ModelExchange,
        allowed::SET_TIME,
        |i| i.set_time(time),
    )
}

pub unsafe fn fmi3SetContinuousStates<M: Fmi3Model>(
    c: fmi3Instance,
    x: *const fmi3Float64,
    n: size_t,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3SetContinuousStates",
        Interface::ModelExchange,
        allowed::SET_CONTINUOUS_STATES,
        |i| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let x = unsafe { slice(x, n, "continuousStates") }?;
            i.set_continuous_states(x)
        },
    )
}

/// The Model Exchange functions that fill an array of n values.
macro_rules! model_exchange_out {
    ($($name:ident, $mask:ident, $what:literal, $method:ident;)*) => {$(
        pub unsafe fn $name<M: Fmi3Model>(
            c: fmi3Instance,
            values: *mut fmi3Float64,
            n: size_t,
        ) -> fmi3Status {
            call_on::<M>(c, stringify!($name), Interface::ModelExchange, allowed::$mask, |i| {
                // SAFETY: the master's arguments of this call (see the helper's contract).
                let out = unsafe { slice_mut(values, n, $what) }?;
                i.$method(out)
            })
        }
    )*};
}

model_exchange_out! {
    fmi3GetContinuousStateDerivatives, GET_DERIVATIVES, "derivatives", derivatives;
    fmi3GetEventIndicators, GET_EVENT_INDICATORS, "eventIndicators", event_indicators;
    fmi3GetContinuousStates, GET_CONTINUOUS_STATES, "continuousStates", continuous_states;
    fmi3GetNominalsOfContinuousStates, GET_NOMINALS, "nominals", nominals;
}

pub unsafe fn fmi3GetNumberOfEventIndicators<M: Fmi3Model>(
    c: fmi3Instance,
    n: *mut size_t,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3GetNumberOfEventIndicators",
        Interface::ModelExchange,
        allowed::GET_NUMBER_OF,
        |_| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            *unsafe { out_ptr(n, "nEventIndicators") }? = M::EVENT_INDICATORS;
            Ok(fmi3OK)
        },
    )
}

pub unsafe fn fmi3GetNumberOfContinuousStates<M: Fmi3Model>(
    c: fmi3Instance,
    n: *mut size_t,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3GetNumberOfContinuousStates",
        Interface::ModelExchange,
        allowed::GET_NUMBER_OF,
        |_| {
            // SAFETY: the master's arguments of this call (see the helper's contract).
            *unsafe { out_ptr(n, "nContinuousStates") }? = M::STATES.len();
            Ok(fmi3OK)
        },
    )
}

pub unsafe fn fmi3GetOutputDerivatives<M: Fmi3Model>(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: size_t,
    _orders: *const fmi3Int32,
    _values: *mut fmi3Float64,
    _n_values: size_t,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3GetOutputDerivatives",
        Interface::CoSimulation,
        allowed::GET_OUTPUT_DERIVATIVES,
        |_| unsupported("fmi3GetOutputDerivatives (maxOutputDerivativeOrder is 0)"),
    )
}

pub unsafe fn fmi3DoStep<M: Fmi3Model>(
    c: fmi3Instance,
    t: fmi3Float64,
    h: fmi3Float64,
    _no_set_prior: fmi3Boolean,
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> fmi3Status {
    call_on::<M>(
        c,
        "fmi3DoStep",
        Interface::CoSimulation,
        allowed::DO_STEP,
        |i| {
            // Every output pointer is checked before the step is taken: a refused call changes
            // nothing.
            // SAFETY: the master's arguments of this call (see the helper's contract).
            let event = unsafe { out_ptr(event_handling_needed, "eventHandlingNeeded") }?;
            // SAFETY: as above.
            let terminate = unsafe { out_ptr(terminate_simulation, "terminateSimulation") }?;
            // SAFETY: as above.
            let early = unsafe { out_ptr(early_return, "earlyReturn") }?;
            // SAFETY: as above.
            let last = unsafe { out_ptr(last_successful_time, "lastSuccessfulTime") }?;
            let (status, report) = i.do_step(t, h)?;
            *event = FMI3_FALSE;
            *terminate = FMI3_FALSE;
            // The FMU never returns early, whether or not earlyReturnAllowed.
            *early = FMI3_FALSE;
            *last = report.last_successful_time;
            Ok(status)
        },
    )
}

pub unsafe fn fmi3ActivateModelPartition<M: Fmi3Model>(
    c: fmi3Instance,
    _clock: fmi3ValueReference,
    _activation_time: fmi3Float64,
) -> fmi3Status {
    call::<M>(c, "fmi3ActivateModelPartition", allowed::ANY, |_| {
        unsupported("fmi3ActivateModelPartition (Scheduled Execution is not provided)")
    })
}
