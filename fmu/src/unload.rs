//! Nothing is left behind when the FMU binary is unloaded (docs/reliability.md, Memory).
//!
//! The tables that can be compile-time constants are (`enumerations`, the crane outputs of
//! `crane_model::needs_crane`). The variable table holds boxed closures and the directional
//! derivative's roles are built from it, so those two are [`handles::unload::Resident`]s: built
//! on first use, handed out as `&'static` to the layers, and freed here. With them go the law
//! designs the model caches (`crane_model::control::stabiliser::release_design_cache`) and the
//! memory of both layers' handle tables.
//!
//! When: a destructor in `.fini_array`, which the dynamic loader runs when `dlclose` drops the
//! last reference to the library (and `exit` runs at the end of the process). Freeing when
//! the last instance is freed would do it too, but fmpy's pattern (instantiate, free, unload,
//! load again) would then build the table once per instance even where the library stays
//! loaded; the destructor frees exactly once per load. It frees only if no instance is alive
//! and no instantiation is running ([`handles::unload::release_unused`]): a master that unloads
//! with live instances (its own error), or a process that exits while another thread uses an
//! instance, keeps the tables, which then go with the mapping or the process.
//!
//! Only on ELF platforms (Linux and the BSDs), where `.fini_array` is the section the loader
//! reads. On Windows (DllMain) and macOS (`__mod_term_func`) nothing is registered, and the
//! tables stay as before: a loss per load and unload there, listed in the docs.

/// The destructor's entry in `.fini_array`: the loader calls every pointer in the section,
/// in reverse order, at unload. `#[used]` keeps it although nothing refers to it.
#[cfg(any(
    target_os = "linux",
    target_os = "android",
    target_os = "freebsd",
    target_os = "netbsd",
    target_os = "openbsd"
))]
#[used]
#[link_section = ".fini_array"]
static RELEASE_AT_UNLOAD: extern "C" fn() = release_at_unload;

/// Called by the loader at unload and at exit: no panic may leave it (it is `extern "C"` and
/// the loader is C), so the release is caught.
#[cfg_attr(
    not(any(
        target_os = "linux",
        target_os = "android",
        target_os = "freebsd",
        target_os = "netbsd",
        target_os = "openbsd"
    )),
    allow(dead_code)
)]
extern "C" fn release_at_unload() {
    let _ = std::panic::catch_unwind(|| {
        release();
    });
}

/// Frees every process-wide table of the FMU if nothing uses it, and tells whether it did.
/// Private: the destructor is its only caller, since Rust code in the same process (a test
/// that reads `Crane::table()` on another thread) may hold a table without a `User`.
fn release() -> bool {
    handles::unload::release_unused(|| {
        // SAFETY: `release_unused` runs this only while no `User` exists: no instance is alive
        // (each holds one for its life) and no fmi2Instantiate / fmi3Instantiate* is running
        // (each holds one from its first step), and those are the only paths of the C API
        // that reach the tables; new users wait until this returns. So no reference that
        // `TABLE.get()` or `ROLES.get()` handed out is in use now or used after (the instances
        // that held them are gone). Rust code that calls `Crane::table()` without an instance
        // (tests, the packager) is single-threaded at exit, when this runs for them.
        unsafe {
            crate::ROLES.release();
            crate::variables::TABLE.release();
        }
        crane_model::control::stabiliser::release_design_cache();
        // Empty now (no instance, and every state belongs to one): freed under their locks.
        fmi2::functions::release_handles();
        fmi3::functions::release_handles();
    })
}
