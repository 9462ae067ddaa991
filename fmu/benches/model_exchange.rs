//! Model Exchange's per-evaluation costs through the layer's C functions (the generic functions
//! the exported symbols forward to, so the same code a master's dlopen reaches, without the
//! PLT): one fmi2GetDerivatives, and one directional-derivative column (∂ẏ/∂x_C, eight
//! unknowns, one known) by forward-mode AD, at a state of the gust run. Figures:
//! docs/performance.md. And what every call pays for its handle check (docs/reliability.md,
//! Handles): a Co-Simulation fmi2DoStep of 10 ms in the gust, a cheap fmi2GetReal of one VR,
//! and the bare check (registry lookup, downcast, try_lock) through `with_instance`.

use std::ffi::{c_char, c_void, CString};
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};

use crane_fmu::Crane;
use fmi2::description::model_guid;
use fmi2::functions::*;
use fmi2::types::*;
use fmi2::FmuModel;

extern "C" fn quiet(
    _env: *mut c_void,
    _name: fmi2String,
    _status: fmi2Status,
    _category: fmi2String,
    _message: fmi2String,
) {
}

/// A value reference of the table by name.
fn vr(name: &str) -> u32 {
    Crane::table()
        .iter()
        .find(|v| v.name == name)
        .map(|v| v.value_reference)
        .expect("a table variable")
}

fn bench(c: &mut Criterion) {
    let name = CString::new("bench").unwrap();
    let guid = CString::new(model_guid::<Crane>()).unwrap();
    type Logger = unsafe extern "C" fn(
        fmi2ComponentEnvironment,
        fmi2String,
        fmi2Status,
        fmi2String,
        fmi2String,
        ...
    );
    // SAFETY: the layer calls the logger with its five fixed arguments only; on the SysV x86-64
    // and AAPCS64 Linux ABIs those are passed as for this non-variadic function.
    let logger: Logger = unsafe {
        std::mem::transmute::<extern "C" fn(_, _, _, _, _), Logger>(
            quiet as extern "C" fn(_, _, _, _, _),
        )
    };
    let callbacks = fmi2CallbackFunctions {
        logger: Some(logger),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    // SAFETY: valid C strings and callbacks that outlive the instance; every later call passes
    // this live instance and arrays of the lengths given.
    unsafe {
        let inst = fmi2Instantiate::<Crane>(
            name.as_ptr(),
            FMI2_MODEL_EXCHANGE,
            guid.as_ptr(),
            std::ptr::null::<c_char>(),
            &callbacks,
            0,
            0,
        );
        assert!(!inst.is_null());
        assert_eq!(
            fmi2SetupExperiment::<Crane>(inst, 0, 0.0, 0.0, 0, 0.0),
            fmi2Status::fmi2OK
        );
        assert_eq!(
            fmi2EnterInitializationMode::<Crane>(inst),
            fmi2Status::fmi2OK
        );
        assert_eq!(
            fmi2ExitInitializationMode::<Crane>(inst),
            fmi2Status::fmi2OK
        );
        let mut info = fmi2EventInfo::default();
        assert_eq!(
            fmi2NewDiscreteStates::<Crane>(inst, &mut info),
            fmi2Status::fmi2OK
        );
        assert_eq!(
            fmi2EnterContinuousTimeMode::<Crane>(inst),
            fmi2Status::fmi2OK
        );
        // In the gust (t = 22 s), at a state of its magnitudes.
        let x = [0.8, -0.2, 0.03, 2e-5, 0.3, -0.1, 0.01, 1e-5];
        assert_eq!(fmi2SetTime::<Crane>(inst, 22.0), fmi2Status::fmi2OK);
        assert_eq!(
            fmi2SetContinuousStates::<Crane>(inst, x.as_ptr(), 8),
            fmi2Status::fmi2OK
        );
        let mut dx = [0.0; 8];
        c.bench_function("fmi2GetDerivatives", |b| {
            b.iter(|| fmi2GetDerivatives::<Crane>(inst, black_box(dx.as_mut_ptr()), 8))
        });
        let unknowns: Vec<u32> = Crane::STATES.iter().map(|s| vr(s.derivative)).collect();
        let known = vr("cuboid.x");
        let seed = 1.0;
        let mut column = [0.0; 8];
        c.bench_function("fmi2GetDirectionalDerivative_column", |b| {
            b.iter(|| {
                fmi2GetDirectionalDerivative::<Crane>(
                    inst,
                    unknowns.as_ptr(),
                    8,
                    &known,
                    1,
                    black_box(&seed),
                    column.as_mut_ptr(),
                )
            })
        });
        assert!(column.iter().all(|v| v.is_finite()));
        fmi2FreeInstance::<Crane>(inst);
    }
}

fn bench_cs(c: &mut Criterion) {
    let name = CString::new("bench-cs").unwrap();
    let guid = CString::new(model_guid::<Crane>()).unwrap();
    // SAFETY: valid C strings; no callbacks; every later call passes this live instance and
    // arrays of the lengths given.
    unsafe {
        let inst = fmi2Instantiate::<Crane>(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            std::ptr::null::<c_char>(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(!inst.is_null());
        assert_eq!(
            fmi2SetupExperiment::<Crane>(inst, 0, 0.0, 0.0, 0, 0.0),
            fmi2Status::fmi2OK
        );
        assert_eq!(
            fmi2EnterInitializationMode::<Crane>(inst),
            fmi2Status::fmi2OK
        );
        assert_eq!(
            fmi2ExitInitializationMode::<Crane>(inst),
            fmi2Status::fmi2OK
        );
        // Into the gust (t = 20 s), where every step is restarted from.
        const H: f64 = 0.01;
        for k in 0..2000 {
            assert_eq!(
                fmi2DoStep::<Crane>(inst, k as f64 * H, H, 1),
                fmi2Status::fmi2OK
            );
        }
        let mut at20: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(
            fmi2GetFMUstate::<Crane>(inst, &mut at20),
            fmi2Status::fmi2OK
        );
        c.bench_function("fmi2DoStep_10ms", |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                let mut done = 0;
                while done < iters {
                    // The gust's next 5 s, again and again (the restore is not timed).
                    assert_eq!(fmi2SetFMUstate::<Crane>(inst, at20), fmi2Status::fmi2OK);
                    let n = (iters - done).min(500);
                    let mut ok = true;
                    let start = std::time::Instant::now();
                    for k in 0..n {
                        ok &= fmi2DoStep::<Crane>(inst, black_box(20.0 + k as f64 * H), H, 1)
                            == fmi2Status::fmi2OK;
                    }
                    total += start.elapsed();
                    assert!(ok, "every timed step succeeded");
                    done += n;
                }
                total
            })
        });
        let x = vr("airship.x");
        let mut out = 0.0;
        c.bench_function("fmi2GetReal_one_vr", |b| {
            b.iter(|| fmi2GetReal::<Crane>(inst, black_box(&x), 1, &mut out))
        });
        c.bench_function("handle_check (lookup + downcast + try_lock)", |b| {
            b.iter(|| fmi2::functions::with_instance::<Crane, _>(black_box(inst), |_| ()))
        });
        fmi2FreeFMUstate::<Crane>(inst, &mut at20);
        fmi2FreeInstance::<Crane>(inst);
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench, bench_cs
}
criterion_main!(benches);
