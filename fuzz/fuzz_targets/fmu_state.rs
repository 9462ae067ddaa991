//! The crane FMU's state deserializer through its C function, fmi2DeSerializeFMUstate, on an
//! initialised Co-Simulation instance; a state it accepts is set (fmi2SetFMUstate) and the FMU
//! steps once (10 ms), and it serializes back to bytes that deserialize again to the same
//! bytes (a state the FMU accepts is one it can save). Every call returns a status: no panic
//! crosses the C ABI, no memory error (the target runs under AddressSanitizer).
#![no_main]

use std::ffi::{c_char, c_void, CString};

use crane_fmu::Crane;
use fmi2::description::model_guid;
use fmi2::functions::*;
use fmi2::types::*;
use fmi2::FmuModel as _;
use libfuzzer_sys::fuzz_target;

extern "C" fn logger(
    _env: *mut c_void,
    _name: fmi2String,
    _status: fmi2Status,
    _category: fmi2String,
    _message: fmi2String,
) {
}

type Logger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

/// An initialised Co-Simulation instance, freed on drop.
struct Fmu(fmi2Component);

impl Fmu {
    fn new() -> Fmu {
        // SAFETY: the layer calls the logger with its five fixed arguments only (fmu/tests/
        // model_exchange.rs): on x86-64 SysV those are passed as to this non-variadic function.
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
            component_environment: std::ptr::null_mut(),
        };
        let guid = CString::new(model_guid::<Crane>()).expect("no NUL in the GUID");
        // SAFETY: valid NUL-terminated strings and callbacks for the duration of the call.
        let c = unsafe {
            fmi2Instantiate::<Crane>(
                c"fuzz".as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                std::ptr::null(),
                &callbacks,
                FMI2_FALSE,
                FMI2_FALSE,
            )
        };
        assert!(!c.is_null(), "the crane instantiates");
        // SAFETY: the live instance just created, in the order FMI prescribes.
        unsafe {
            assert_eq!(
                fmi2SetupExperiment::<Crane>(c, FMI2_FALSE, 0.0, 0.0, FMI2_FALSE, 0.0),
                fmi2Status::fmi2OK
            );
            assert_eq!(fmi2EnterInitializationMode::<Crane>(c), fmi2Status::fmi2OK);
            assert_eq!(fmi2ExitInitializationMode::<Crane>(c), fmi2Status::fmi2OK);
        }
        Fmu(c)
    }

    /// The bytes of `state`, if the FMU serializes it.
    fn serialize(&self, state: fmi2FMUstate) -> Option<Vec<u8>> {
        let mut n: usize = 0;
        // SAFETY: the live instance, a state of it, a valid out pointer.
        if unsafe { fmi2SerializedFMUstateSize::<Crane>(self.0, state, &mut n) }
            != fmi2Status::fmi2OK
        {
            return None;
        }
        let mut bytes = vec![0 as c_char; n];
        // SAFETY: as above, with a buffer of the size the FMU asked for.
        let ok = unsafe { fmi2SerializeFMUstate::<Crane>(self.0, state, bytes.as_mut_ptr(), n) };
        (ok == fmi2Status::fmi2OK).then(|| bytes.iter().map(|&b| b as u8).collect())
    }

    /// Deserializes `bytes`: the state, or None if refused.
    fn deserialize(&self, bytes: &[u8]) -> Option<fmi2FMUstate> {
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: the live instance, `bytes.len()` readable bytes, a valid out pointer.
        let status = unsafe {
            fmi2DeSerializeFMUstate::<Crane>(
                self.0,
                bytes.as_ptr() as *const c_char,
                bytes.len(),
                &mut state,
            )
        };
        match status {
            fmi2Status::fmi2OK => Some(state),
            _ => {
                assert!(state.is_null(), "a refused state handed out a state");
                None
            }
        }
    }

    fn free_state(&self, mut state: fmi2FMUstate) {
        // SAFETY: a state this instance made, freed once.
        assert_eq!(
            unsafe { fmi2FreeFMUstate::<Crane>(self.0, &mut state) },
            fmi2Status::fmi2OK
        );
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: the instance this target created, freed once.
        unsafe { fmi2FreeInstance::<Crane>(self.0) };
    }
}

fuzz_target!(|bytes: &[u8]| {
    let _ = Crane::table();
    let fmu = Fmu::new();
    let Some(state) = fmu.deserialize(bytes) else {
        return;
    };
    let again = fmu.serialize(state).expect("an accepted state serializes");
    // SAFETY: the live instance and a state it deserialized.
    let set = unsafe { fmi2SetFMUstate::<Crane>(fmu.0, state) };
    if set == fmi2Status::fmi2OK {
        let mut t = 0.0;
        // SAFETY: the live instance, a valid out pointer.
        let st = unsafe { fmi2GetRealStatus::<Crane>(fmu.0, LAST_SUCCESSFUL_TIME, &mut t) };
        if st == fmi2Status::fmi2OK {
            // SAFETY: the live instance. Any status is fine: a state may hold values the model
            // refuses to step from; it must say so, not crash.
            let _ = unsafe { fmi2DoStep::<Crane>(fmu.0, t, 0.01, FMI2_TRUE) };
        }
    }
    fmu.free_state(state);
    let state = fmu
        .deserialize(&again)
        .expect("a state the FMU wrote reads back");
    assert_eq!(
        fmu.serialize(state).as_deref(),
        Some(&again[..]),
        "serialization is not stable"
    );
    fmu.free_state(state);
});
