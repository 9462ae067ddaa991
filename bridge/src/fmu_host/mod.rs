//! Hosts any FMI 2.0 or FMI 3.0 Co-Simulation FMU: unzips it into a private temporary folder,
//! reads its `modelDescription.xml`, takes the version from its `fmiVersion` attribute ("2.0" or
//! "3.0"), loads the binary (`binaries/linux64/` or `binaries/x86_64-linux/`) with `dlopen`,
//! resolves that version's functions and drives instances by variable name through one API.
//! An FMI 3 archive is seen through its FMI 2-style scalar view (module `fmi3_view`): array
//! elements are scalars named as in FMI 2 (`winch[3].tension`). Nothing here knows the crane
//! model.

mod api;
mod fmi3_view;

use std::ffi::{c_char, c_void, CStr, CString};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use fmi2::types::*;
use model_description::{ModelDescription, VariableKind};

use api::{Api, Api3, Fmi3Boolean};
use fmi3_view::{Slot, Ty};

/// The FMI version of a loaded archive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiVersion {
    V2,
    V3,
}

/// The functions of one FMI version, with what the FMI 3 side needs to map the scalar view.
enum Backend {
    V2(Api),
    V3 {
        api: Api3,
        /// Handle of the scalar view → FMI 3 variable and element.
        slots: std::collections::HashMap<u32, Slot>,
        /// FMI 3 element names (`p.q[k]`) → view names.
        aliases: std::collections::HashMap<String, String>,
        instantiation_token: String,
    },
}

/// An error of the host: which FMU, which function, what status or cause.
#[derive(Debug, Clone, PartialEq)]
pub struct HostError {
    pub fmu: String,
    pub function: String,
    pub status: Option<fmi2Status>,
    pub message: String,
}

impl fmt::Display for HostError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.status {
            Some(s) => write!(f, "{}: {} returned {:?}", self.fmu, self.function, s)?,
            None => write!(f, "{}: {}", self.fmu, self.function)?,
        }
        if !self.message.is_empty() {
            write!(f, ": {}", self.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for HostError {}

/// A message the FMU logged.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

/// A folder removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(fmu_name: &str) -> std::io::Result<TempDir> {
        use std::os::unix::fs::DirBuilderExt;
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let path = std::env::temp_dir().join(format!(
            "fmu-{}-{}-{}-{nanos}",
            fmu_name,
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::DirBuilder::new().mode(0o700).create(&path)?;
        Ok(TempDir(path))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A loaded FMU: its description and its resolved functions.
pub struct Fmu {
    name: String,
    description: ModelDescription,
    backend: Backend,
    handle: *mut c_void,
    dir: TempDir,
}

// SAFETY: the library handle and function pointers are process-wide and immutable; instances
// carry their own state.
unsafe impl Send for Fmu {}
// SAFETY: as for Send: shared use only reads the handle and the function pointers.
unsafe impl Sync for Fmu {}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: the handle came from dlopen and every instance borrowing this Fmu is gone.
        unsafe { libc::dlclose(self.handle) };
    }
}

fn unzip(archive: &Path, into: &Path) -> Result<(), String> {
    let file = std::fs::File::open(archive).map_err(|e| e.to_string())?;
    let mut zip = zip::ZipArchive::new(file).map_err(|e| format!("not a zip archive: {e}"))?;
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| e.to_string())?;
        // Entries that would land outside the folder are refused (zip-slip).
        let Some(rel) = entry.enclosed_name() else {
            return Err(format!("archive entry {i} escapes the folder"));
        };
        let path = into.join(rel);
        if entry.is_dir() {
            std::fs::create_dir_all(&path).map_err(|e| e.to_string())?;
        } else {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).map_err(|e| e.to_string())?;
            }
            let mut out = std::fs::File::create(&path).map_err(|e| e.to_string())?;
            std::io::copy(&mut entry, &mut out).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// What a modelDescription.xml says the host needs: the description (an FMI 3 one as its
/// scalar view), the binaries' platform folder, the Co-Simulation model identifier, and for
/// FMI 3 the view's slots, aliases and instantiation token.
type Described = (
    ModelDescription,
    &'static str,
    Option<String>,
    Option<(
        std::collections::HashMap<u32, Slot>,
        std::collections::HashMap<String, String>,
        String,
    )>,
);

/// Reads a modelDescription.xml of either version (by its `fmiVersion` attribute).
fn describe(xml: &str) -> Result<Described, String> {
    #[derive(serde::Deserialize)]
    struct Version {
        #[serde(rename = "@fmiVersion", default)]
        fmi_version: Option<String>,
    }
    let version = quick_xml::de::from_str::<Version>(xml)
        .map_err(|e| e.to_string())?
        .fmi_version;
    let described = match version.as_deref() {
        Some("2.0") => {
            let d = ModelDescription::from_xml(xml).map_err(|e| e.to_string())?;
            let id = d.co_simulation.as_ref().map(|c| c.model_identifier.clone());
            (d, "linux64", id, None)
        }
        Some(v) if v.starts_with("3.") => {
            let m: fmi3_view::Md3 = quick_xml::de::from_str(xml)
                .map_err(|e| format!("modelDescription.xml (FMI 3.0): {e}"))?;
            let view = fmi3_view::View::of(&m, &m.instantiation_token)
                .map_err(|e| format!("modelDescription.xml (FMI 3.0): {e}"))?;
            let id = m.co_simulation.as_ref().map(|c| c.model_identifier.clone());
            (
                view.description,
                "x86_64-linux",
                id,
                Some((view.slots, view.aliases, m.instantiation_token)),
            )
        }
        other => {
            return Err(format!(
                "fmiVersion {} is not supported: this host serves FMI 2.0 and FMI 3.0 \
                 Co-Simulation archives",
                other.map_or_else(|| "(missing)".into(), |v| format!("\"{v}\""))
            ))
        }
    };
    Ok(described)
}

/// The description an archive's modelDescription.xml gives the host, and its FMI version: the
/// reader [`Fmu::load`] uses, without the archive and the binary. Public (hidden) for the fuzz
/// target of the modelDescription reader.
#[doc(hidden)]
pub fn read_model_description(xml: &str) -> Result<(ModelDescription, FmiVersion), String> {
    let (description, _, _, v3) = describe(xml)?;
    let version = if v3.is_some() {
        FmiVersion::V3
    } else {
        FmiVersion::V2
    };
    Ok((description, version))
}

impl Fmu {
    /// Loads a `.fmu` archive.
    pub fn load(path: &Path) -> Result<Fmu, HostError> {
        let name = path
            .file_stem()
            .map_or_else(|| "fmu".into(), |s| s.to_string_lossy().into_owned());
        let err = |function: &str, message: String| HostError {
            fmu: name.clone(),
            function: function.into(),
            status: None,
            message,
        };
        let dir = TempDir::new(&name).map_err(|e| err("unpacking", e.to_string()))?;
        unzip(path, &dir.0).map_err(|e| err("unpacking", format!("{}: {e}", path.display())))?;
        let xml = std::fs::read_to_string(dir.0.join("modelDescription.xml"))
            .map_err(|e| err("reading modelDescription.xml", e.to_string()))?;
        let (description, platform, id, v3) =
            describe(&xml).map_err(|e| err("reading modelDescription.xml", e))?;
        let id = id.ok_or_else(|| {
            err(
                "reading modelDescription.xml",
                "not a Co-Simulation FMU (no <CoSimulation> element)".into(),
            )
        })?;
        let so = dir
            .0
            .join("binaries")
            .join(platform)
            .join(format!("{id}.so"));
        if !so.is_file() {
            return Err(err(
                "dlopen",
                format!(
                    "the archive has no binary binaries/{platform}/{id}.so (FMI {} on Linux x86-64)",
                    if v3.is_some() { "3.0" } else { "2.0" }
                ),
            ));
        }
        let c_path = CString::new(so.to_string_lossy().as_bytes())
            .map_err(|e| err("dlopen", e.to_string()))?;
        // SAFETY: a NUL-terminated path; RTLD_LOCAL keeps this FMU's symbols to itself.
        let handle = unsafe { libc::dlopen(c_path.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
        if handle.is_null() {
            // SAFETY: dlerror returns a static C string or null.
            let why = unsafe { libc::dlerror() };
            let why = if why.is_null() {
                "unknown error".into()
            } else {
                // SAFETY: not null: dlerror's NUL-terminated message, read before any other dl call.
                unsafe { CStr::from_ptr(why) }
                    .to_string_lossy()
                    .into_owned()
            };
            return Err(err("dlopen", format!("{}: {why}", so.display())));
        }
        let resolved = match v3 {
            // SAFETY: the handle is live and of an FMI 2.0 binary; each symbol is resolved by its
            // standard name and type.
            None => unsafe { Api::resolve(handle) }.map(Backend::V2),
            Some((slots, aliases, instantiation_token)) => {
                // SAFETY: as above, of an FMI 3.0 binary.
                unsafe { Api3::resolve(handle) }.map(|api| Backend::V3 {
                    api,
                    slots,
                    aliases,
                    instantiation_token,
                })
            }
        };
        let backend = match resolved {
            Ok(b) => b,
            Err(missing) => {
                // SAFETY: the live handle from dlopen above, used by nothing else.
                unsafe { libc::dlclose(handle) };
                return Err(err("dlsym", format!("missing function {missing}")));
            }
        };
        Ok(Fmu {
            name: description.model_name.clone(),
            description,
            backend,
            handle,
            dir,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The model description; of an FMI 3.0 archive, its FMI 2-style scalar view (array
    /// elements as scalars `p[k].q`, whose value references are the host's handles).
    pub fn description(&self) -> &ModelDescription {
        &self.description
    }

    /// The archive's FMI version, from its modelDescription.xml.
    pub fn fmi_version(&self) -> FmiVersion {
        match self.backend {
            Backend::V2(_) => FmiVersion::V2,
            Backend::V3 { .. } => FmiVersion::V3,
        }
    }

    /// The unpacked folder (its `resources/` is passed to instances).
    pub fn folder(&self) -> &Path {
        &self.dir.0
    }

    /// A new instance, named for logs.
    pub fn instantiate(
        &self,
        instance_name: &str,
        logging_on: bool,
    ) -> Result<Instance<'_>, HostError> {
        let sink = Box::new(Sink {
            fmu: self.name.clone(),
            instance: instance_name.to_string(),
            messages: Mutex::new(Kept::default()),
        });
        let f = |f2: &'static str, f3: &'static str| match self.backend {
            Backend::V2(_) => f2,
            Backend::V3 { .. } => f3,
        };
        let function = f("fmi2Instantiate", "fmi3InstantiateCoSimulation");
        let name =
            CString::new(instance_name).map_err(|e| self.error(function, None, e.to_string()))?;
        let (c, callbacks) = match &self.backend {
            Backend::V2(api) => {
                let callbacks = Box::new(fmi2CallbackFunctions {
                    logger: Some(api::crane_host_logger),
                    allocate_memory: Some(libc_calloc),
                    free_memory: Some(libc_free),
                    step_finished: None,
                    component_environment: (&*sink as *const Sink).cast_mut().cast(),
                });
                let guid = CString::new(self.description.guid.as_str())
                    .map_err(|e| self.error(function, None, e.to_string()))?;
                let resources = CString::new(file_uri(&self.dir.0.join("resources")))
                    .map_err(|e| self.error(function, None, e.to_string()))?;
                // SAFETY: every argument is valid for the call; `callbacks` and `sink` are boxed
                // and outlive the instance (dropped after fmi2FreeInstance).
                let c = unsafe {
                    (api.instantiate)(
                        name.as_ptr(),
                        FMI2_CO_SIMULATION,
                        guid.as_ptr(),
                        resources.as_ptr(),
                        &*callbacks,
                        FMI2_FALSE,
                        logging_on as fmi2Boolean,
                    )
                };
                (c, Some(callbacks))
            }
            Backend::V3 {
                api,
                instantiation_token,
                ..
            } => {
                let token = CString::new(instantiation_token.as_str())
                    .map_err(|e| self.error(function, None, e.to_string()))?;
                // FMI 3.0: the resources folder as an absolute path with a trailing separator.
                let resources = CString::new(format!(
                    "{}/",
                    self.dir.0.join("resources").to_string_lossy()
                ))
                .map_err(|e| self.error(function, None, e.to_string()))?;
                // SAFETY: every string is NUL-terminated and outlives the call; no required
                // intermediate variables (null, 0); the environment is the boxed `sink`, which
                // outlives the instance (dropped after fmi3FreeInstance); the log callback has
                // fmi3LogMessageCallback's signature; no intermediate-update callback.
                let c = unsafe {
                    (api.instantiate)(
                        name.as_ptr(),
                        token.as_ptr(),
                        resources.as_ptr(),
                        0,
                        u8::from(logging_on),
                        0,
                        0,
                        std::ptr::null(),
                        0,
                        (&*sink as *const Sink).cast_mut().cast(),
                        Some(crane_host_log3),
                        None,
                    )
                };
                (c, None)
            }
        };
        if c.is_null() {
            let why = sink
                .take()
                .into_iter()
                .map(|m| m.message)
                .collect::<Vec<_>>()
                .join("; ");
            return Err(self.error(
                function,
                None,
                if why.is_empty() {
                    "returned NULL".into()
                } else {
                    why
                },
            ));
        }
        Ok(Instance {
            fmu: self,
            c,
            sink,
            seen: std::cell::Cell::new(0),
            _callbacks: callbacks,
            experiment: (0.0, None),
        })
    }

    fn error(&self, function: &str, status: Option<fmi2Status>, message: String) -> HostError {
        HostError {
            fmu: self.name.clone(),
            function: function.into(),
            status,
            message,
        }
    }

    /// The value reference and type element of a variable.
    /// Of an FMI 3.0 archive, an array element is found by its view name (`winch[3].tension`)
    /// or its FMI 3 element name (`winch.tension[3]`).
    pub fn variable(&self, name: &str) -> Result<(u32, &VariableKind), HostError> {
        let alias = match &self.backend {
            Backend::V3 { aliases, .. } => aliases.get(name).map(String::as_str),
            Backend::V2(_) => None,
        };
        self.description
            .variable(name)
            .or_else(|| alias.and_then(|a| self.description.variable(a)))
            .map(|(_, v)| (v.value_reference, &v.kind))
            .ok_or_else(|| {
                self.error(
                    "variable lookup",
                    None,
                    format!("no variable named '{name}'"),
                )
            })
    }
}

/// The FMU's allocateMemory callback (FMI 2.0: calloc semantics).
unsafe extern "C" fn libc_calloc(n: libc::size_t, size: libc::size_t) -> *mut c_void {
    // SAFETY: calloc accepts any sizes (null on failure or overflow).
    unsafe { libc::calloc(n, size) }
}

/// The FMU's freeMemory callback.
unsafe extern "C" fn libc_free(p: *mut c_void) {
    // SAFETY: FMI lets an FMU free only what allocateMemory (calloc above) returned, or null.
    unsafe { libc::free(p) }
}

/// Where an instance's log messages go: the `log` facade, and a buffer for the caller.
struct Sink {
    fmu: String,
    /// The instance's name (FMI 3.0's log callback does not pass it).
    instance: String,
    messages: Mutex<Kept>,
}

/// The messages kept for the caller, and how many were ever logged (to tell which ones the
/// latest call logged).
#[derive(Default)]
struct Kept {
    list: Vec<LogMessage>,
    logged: u64,
}

impl Sink {
    fn take(&self) -> Vec<LogMessage> {
        std::mem::take(&mut self.messages.lock().unwrap_or_else(|e| e.into_inner()).list)
    }
}

/// Why a call failed, from the messages it logged: the latest discard or worse among the last
/// `fresh` of `kept` (only those: an older call's error is not this one's).
fn call_error(kept: &[LogMessage], fresh: usize) -> String {
    kept[kept.len() - fresh.min(kept.len())..]
        .iter()
        .rev()
        .find(|m| m.status >= fmi2Status::fmi2Discard)
        .map_or_else(
            || "the FMU logged no error message for this call".into(),
            |m| m.message.clone(),
        )
}

/// A status from a foreign binary: unknown values count as fatal.
pub fn status_from(code: libc::c_int) -> fmi2Status {
    use fmi2Status::*;
    match code {
        0 => fmi2OK,
        1 => fmi2Warning,
        2 => fmi2Discard,
        3 => fmi2Error,
        5 => fmi2Pending,
        _ => fmi2Fatal,
    }
}

/// At most this many messages are kept per instance between two `take_messages` (the oldest
/// go first); the log facade sees every one.
const MAX_KEPT_MESSAGES: usize = 1000;

/// A `file://` URI of a path, percent-encoding everything but unreserved characters and '/'.
fn file_uri(path: &Path) -> String {
    use std::os::unix::ffi::OsStrExt;
    let mut uri = String::from("file://");
    for &b in path.as_os_str().as_bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

/// Called by the C shim with the formatted message; the status is a plain int from C.
#[no_mangle]
extern "C" fn crane_host_log(
    env: *mut c_void,
    instance: *const c_char,
    status: libc::c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let _ = std::panic::catch_unwind(|| {
        let text = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: the FMU passes C strings, the shim a NUL-terminated buffer.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        let status = status_from(status);
        let msg = LogMessage {
            status,
            category: text(category),
            message: text(message),
        };
        if env.is_null() {
            return;
        }
        // SAFETY: env is the Sink this host registered for the instance.
        let sink = unsafe { &*(env as *const Sink) };
        let level = match status {
            fmi2Status::fmi2OK | fmi2Status::fmi2Pending => log::Level::Info,
            fmi2Status::fmi2Warning | fmi2Status::fmi2Discard => log::Level::Warn,
            fmi2Status::fmi2Error | fmi2Status::fmi2Fatal => log::Level::Error,
        };
        log::log!(target: "fmu", level, "[{} {}] {}: {}", sink.fmu, text(instance), msg.category, msg.message);
        let mut kept = sink.messages.lock().unwrap_or_else(|e| e.into_inner());
        if kept.list.len() >= MAX_KEPT_MESSAGES {
            kept.list.remove(0);
        }
        kept.list.push(msg);
        kept.logged += 1;
    });
}

/// The FMI 3.0 log callback (fmi3LogMessageCallback: not variadic). The status is a plain int
/// from C (fmi3Status: 0 OK … 4 Fatal).
unsafe extern "C" fn crane_host_log3(
    env: *mut c_void,
    status: libc::c_int,
    category: *const c_char,
    message: *const c_char,
) {
    if env.is_null() {
        return;
    }
    let instance = std::panic::catch_unwind(|| {
        // SAFETY: env is the Sink this host registered for the instance.
        let sink = unsafe { &*(env as *const Sink) };
        CString::new(sink.instance.as_str()).unwrap_or_default()
    });
    let Ok(instance) = instance else { return };
    crane_host_log(env, instance.as_ptr(), status, category, message);
}

/// A saved FMU state of one instance (fmi2FMUstate or fmi3FMUState).
pub struct FmuState(fmi2FMUstate);

/// A live FMU instance; freed when dropped.
pub struct Instance<'a> {
    fmu: &'a Fmu,
    c: fmi2Component,
    sink: Box<Sink>,
    /// How many messages had been logged when the last call was checked.
    seen: std::cell::Cell<u64>,
    /// The FMI 2.0 callbacks (FMI 3.0 takes the log callback as an argument).
    _callbacks: Option<Box<fmi2CallbackFunctions>>,
    /// Start and stop time from `setup_experiment`, for fmi3EnterInitializationMode.
    experiment: (f64, Option<f64>),
}

// SAFETY: an FMI instance may be used from any thread, one call at a time (FMI 2.0 §2.1.5);
// `&mut self` methods guarantee the one-at-a-time.
unsafe impl Send for Instance<'_> {}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        match &self.fmu.backend {
            // SAFETY: `c` is this instance's live component.
            Backend::V2(api) => unsafe { (api.free_instance)(self.c) },
            // SAFETY: `c` is this instance's live fmi3Instance.
            Backend::V3 { api, .. } => unsafe { (api.free_instance)(self.c) },
        }
    }
}

impl Instance<'_> {
    /// The call's status; an error names what the call itself logged (every call is checked,
    /// so the messages since the last check are this call's).
    fn check(&self, function: &str, code: libc::c_int) -> Result<fmi2Status, HostError> {
        let status = status_from(code);
        let kept = self.sink.messages.lock().unwrap_or_else(|e| e.into_inner());
        let fresh = kept.logged - self.seen.replace(kept.logged);
        if status <= fmi2Status::fmi2Warning {
            Ok(status)
        } else {
            let why = call_error(&kept.list, usize::try_from(fresh).unwrap_or(usize::MAX));
            drop(kept);
            Err(self.fmu.error(function, Some(status), why))
        }
    }

    /// The FMU this is an instance of.
    pub fn fmu(&self) -> &Fmu {
        self.fmu
    }

    /// The messages logged since the last call.
    pub fn take_messages(&self) -> Vec<LogMessage> {
        self.sink.take()
    }

    /// The function's name in this instance's FMI version.
    fn fname(&self, f2: &'static str, f3: &'static str) -> &'static str {
        match self.fmu.backend {
            Backend::V2(_) => f2,
            Backend::V3 { .. } => f3,
        }
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Result<(), HostError> {
        let function = self.fname("fmi2SetDebugLogging", "fmi3SetDebugLogging");
        let owned: Vec<CString> = categories
            .iter()
            .map(|c| CString::new(*c).map_err(|e| self.fmu.error(function, None, e.to_string())))
            .collect::<Result<_, _>>()?;
        let ptrs: Vec<fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        let s = match &self.fmu.backend {
            // SAFETY: `c` is this instance's live component; `ptrs` holds ptrs.len()
            // NUL-terminated strings that outlive the call.
            Backend::V2(api) => unsafe {
                (api.set_debug_logging)(self.c, on as fmi2Boolean, ptrs.len(), ptrs.as_ptr())
            },
            // SAFETY: as above, for the live fmi3Instance.
            Backend::V3 { api, .. } => unsafe {
                (api.set_debug_logging)(self.c, u8::from(on), ptrs.len(), ptrs.as_ptr())
            },
        };
        self.check(function, s).map(drop)
    }

    /// FMI 2.0: fmi2SetupExperiment; FMI 3.0: kept for fmi3EnterInitializationMode, which
    /// takes the start and stop time.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), HostError> {
        let api = match &self.fmu.backend {
            Backend::V2(api) => api,
            Backend::V3 { .. } => {
                self.experiment = (start, stop);
                return Ok(());
            }
        };
        // SAFETY: `c` is this instance's live component; the arguments are plain numbers.
        let s = unsafe {
            (api.setup_experiment)(
                self.c,
                FMI2_FALSE,
                0.0,
                start,
                stop.is_some() as fmi2Boolean,
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", s).map(drop)
    }

    pub fn enter_initialization_mode(&mut self) -> Result<(), HostError> {
        match &self.fmu.backend {
            Backend::V2(api) => {
                self.call("fmi2EnterInitializationMode", api.enter_initialization_mode)
            }
            Backend::V3 { api, .. } => {
                let (start, stop) = self.experiment;
                // SAFETY: `c` is this instance's live fmi3Instance; the arguments are plain
                // numbers (no tolerance defined).
                let s = unsafe {
                    (api.enter_initialization_mode)(
                        self.c,
                        0,
                        0.0,
                        start,
                        u8::from(stop.is_some()),
                        stop.unwrap_or(0.0),
                    )
                };
                self.check("fmi3EnterInitializationMode", s).map(drop)
            }
        }
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), HostError> {
        match &self.fmu.backend {
            Backend::V2(api) => {
                self.call("fmi2ExitInitializationMode", api.exit_initialization_mode)
            }
            Backend::V3 { api, .. } => {
                self.call("fmi3ExitInitializationMode", api.exit_initialization_mode)
            }
        }
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        let api = match &self.fmu.backend {
            Backend::V2(api) => {
                // noSetFMUStatePriorToCurrentPoint is false: the caller may restore an earlier
                // state.
                // SAFETY: `c` is this instance's live component; the arguments are plain numbers.
                let s = unsafe { (api.do_step)(self.c, t, h, FMI2_FALSE) };
                return self.check("fmi2DoStep", s).map(drop);
            }
            Backend::V3 { api, .. } => api,
        };
        let (mut event, mut terminate, mut early) = (0u8, 0u8, 0u8);
        let mut last = t;
        // SAFETY: `c` is this instance's live fmi3Instance; the four outputs are locals the FMU
        // writes (fmi3Boolean is one byte, read back as u8).
        let s = unsafe {
            (api.do_step)(
                self.c,
                t,
                h,
                0,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last,
            )
        };
        self.check("fmi3DoStep", s)?;
        if terminate != 0 {
            return Err(self.fmu.error(
                "fmi3DoStep",
                None,
                format!("the FMU asked to terminate the simulation (at t = {last} s)"),
            ));
        }
        if early != 0 {
            // Early return was not allowed at instantiation: an FMU that returns early anyway
            // did not complete the step.
            return Err(self.fmu.error(
                "fmi3DoStep",
                None,
                format!("returned early at t = {last} s, which was not allowed"),
            ));
        }
        Ok(())
    }

    pub fn terminate(&mut self) -> Result<(), HostError> {
        match &self.fmu.backend {
            Backend::V2(api) => self.call("fmi2Terminate", api.terminate),
            Backend::V3 { api, .. } => self.call("fmi3Terminate", api.terminate),
        }
    }

    pub fn reset(&mut self) -> Result<(), HostError> {
        let r = match &self.fmu.backend {
            Backend::V2(api) => self.call("fmi2Reset", api.reset),
            Backend::V3 { api, .. } => self.call("fmi3Reset", api.reset),
        };
        self.experiment = (0.0, None);
        r
    }

    /// One of the functions that take only the instance.
    fn call(
        &mut self,
        function: &str,
        f: unsafe extern "C" fn(fmi2Component) -> libc::c_int,
    ) -> Result<(), HostError> {
        // SAFETY: `f` was resolved from this FMU with that signature, and `c` is this
        // instance's live component (fmi2Component and fmi3Instance are both `void*`).
        let s = unsafe { f(self.c) };
        self.check(function, s).map(drop)
    }

    /// One of fmi2Get{Real,Integer,Boolean}: `out[i]` receives the value of `vrs[i]`.
    fn get<T>(
        &mut self,
        function: &str,
        f: unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut T) -> libc::c_int,
        vrs: &[u32],
        out: &mut [T],
    ) -> Result<(), HostError> {
        self.same_length(function, vrs.len(), out.len())?;
        // SAFETY: `f` was resolved from this FMU with that signature, `c` is this instance's
        // live component, and both arrays hold vrs.len() elements for the call's duration.
        let s = unsafe { f(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        self.check(function, s).map(drop)
    }

    /// One of fmi2Set{Real,Integer,Boolean}: `vrs[i]` is set to `values[i]`.
    fn set<T>(
        &mut self,
        function: &str,
        f: unsafe extern "C" fn(fmi2Component, *const u32, usize, *const T) -> libc::c_int,
        vrs: &[u32],
        values: &[T],
    ) -> Result<(), HostError> {
        self.same_length(function, vrs.len(), values.len())?;
        // SAFETY: as in `get`; the FMU only reads the arrays.
        let s = unsafe { f(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) };
        self.check(function, s).map(drop)
    }

    fn same_length(&self, function: &str, vrs: usize, values: usize) -> Result<(), HostError> {
        if vrs == values {
            Ok(())
        } else {
            Err(self.fmu.error(
                function,
                None,
                format!("{vrs} value references but {values} values"),
            ))
        }
    }

    /// The FMI 3 slots of view handles, each of one of the types `want`.
    fn slots(&self, function: &str, vrs: &[u32], want: &[Ty]) -> Result<Vec<Slot>, HostError> {
        let Backend::V3 { slots, .. } = &self.fmu.backend else {
            unreachable!("only the FMI 3 backend has slots")
        };
        vrs.iter()
            .map(|vr| match slots.get(vr) {
                Some(s) if want.contains(&s.ty) => Ok(*s),
                Some(s) => Err(self.fmu.error(
                    function,
                    None,
                    format!("value reference {vr} is of type {:?}", s.ty),
                )),
                None => Err(self.fmu.error(
                    function,
                    None,
                    format!("no variable of value reference {vr}"),
                )),
            })
            .collect()
    }

    /// The FMI 3 value references a get or set of `slots` moves (each array once, whole), the
    /// number of values, and where each slot's value is among them.
    fn plan(slots: &[Slot]) -> (Vec<u32>, usize, Vec<usize>) {
        let mut vrs = Vec::with_capacity(slots.len());
        let mut arrays: Vec<(u32, usize)> = Vec::new();
        let mut at = Vec::with_capacity(slots.len());
        let mut total = 0;
        for s in slots {
            if s.len == 1 {
                vrs.push(s.vr);
                at.push(total);
                total += 1;
            } else {
                let first = match arrays.iter().find(|(vr, _)| *vr == s.vr) {
                    Some(&(_, first)) => first,
                    None => {
                        arrays.push((s.vr, total));
                        vrs.push(s.vr);
                        total += s.len;
                        total - s.len
                    }
                };
                at.push(first + s.index);
            }
        }
        (vrs, total, at)
    }

    /// One of fmi3Get{Float64,Int32,Int64,Boolean}: `out[i]` receives the value of `slots[i]`.
    fn get3<T: Copy + Default>(
        &mut self,
        function: &str,
        f: unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut T, usize) -> libc::c_int,
        slots: &[Slot],
        out: &mut [T],
    ) -> Result<(), HostError> {
        self.same_length(function, slots.len(), out.len())?;
        if slots.is_empty() {
            return Ok(());
        }
        let (vrs, total, at) = Self::plan(slots);
        let mut values = vec![T::default(); total];
        // SAFETY: `f` was resolved from this FMU with that signature, `c` is this instance's
        // live fmi3Instance; `vrs` holds vrs.len() references whose values number `total`
        // (arrays whole), the length of `values`; both outlive the call.
        let s = unsafe {
            f(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                values.as_mut_ptr(),
                values.len(),
            )
        };
        self.check(function, s)?;
        for (o, &i) in out.iter_mut().zip(&at) {
            *o = values[i];
        }
        Ok(())
    }

    /// One of fmi3Set{Float64,Int32,Int64,Boolean}: `slots[i]` is set to `values[i]`; an array
    /// is read first and written whole with the elements changed.
    fn set3<T: Copy + Default>(
        &mut self,
        function: (&str, &str),
        get: unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut T, usize) -> libc::c_int,
        set: unsafe extern "C" fn(fmi2Component, *const u32, usize, *const T, usize) -> libc::c_int,
        slots: &[Slot],
        values: &[T],
    ) -> Result<(), HostError> {
        self.same_length(function.1, slots.len(), values.len())?;
        if slots.is_empty() {
            return Ok(());
        }
        let (vrs, total, at) = Self::plan(slots);
        let mut all = vec![T::default(); total];
        if total != slots.len() {
            // SAFETY: as in `get3`.
            let s = unsafe { get(self.c, vrs.as_ptr(), vrs.len(), all.as_mut_ptr(), all.len()) };
            self.check(function.0, s)?;
        }
        for (&i, v) in at.iter().zip(values) {
            all[i] = *v;
        }
        // SAFETY: as in `get3`; the FMU only reads the arrays.
        let s = unsafe { set(self.c, vrs.as_ptr(), vrs.len(), all.as_ptr(), all.len()) };
        self.check(function.1, s).map(drop)
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        let f = match &self.fmu.backend {
            Backend::V2(api) => return self.get("fmi2GetReal", api.get_real, vrs, out),
            Backend::V3 { api, .. } => api.get_float64,
        };
        let slots = self.slots("fmi3GetFloat64", vrs, &[Ty::Float64])?;
        self.get3("fmi3GetFloat64", f, &slots, out)
    }

    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), HostError> {
        let (g, f) = match &self.fmu.backend {
            Backend::V2(api) => return self.set("fmi2SetReal", api.set_real, vrs, values),
            Backend::V3 { api, .. } => (api.get_float64, api.set_float64),
        };
        let slots = self.slots("fmi3SetFloat64", vrs, &[Ty::Float64])?;
        self.set3(("fmi3GetFloat64", "fmi3SetFloat64"), g, f, &slots, values)
    }

    /// Integers and enumerations (FMI 3.0: Int32 and, for enumerations, Int64).
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), HostError> {
        let (f32_, f64_) = match &self.fmu.backend {
            Backend::V2(api) => return self.get("fmi2GetInteger", api.get_integer, vrs, out),
            Backend::V3 { api, .. } => (api.get_int32, api.get_int64),
        };
        self.same_length("fmi3GetInt32", vrs.len(), out.len())?;
        let slots = self.slots("fmi3GetInt32", vrs, &[Ty::Int32, Ty::Int64])?;
        let (i32s, i64s): (Vec<usize>, Vec<usize>) =
            (0..slots.len()).partition(|&i| slots[i].ty == Ty::Int32);
        let pick = |idx: &[usize]| idx.iter().map(|&i| slots[i]).collect::<Vec<_>>();
        let mut a = vec![0i32; i32s.len()];
        self.get3("fmi3GetInt32", f32_, &pick(&i32s), &mut a)?;
        let mut b = vec![0i64; i64s.len()];
        self.get3("fmi3GetInt64", f64_, &pick(&i64s), &mut b)?;
        for (&i, v) in i32s.iter().zip(a) {
            out[i] = v;
        }
        for (&i, v) in i64s.iter().zip(b) {
            out[i] = i32::try_from(v).map_err(|_| {
                self.fmu.error(
                    "fmi3GetInt64",
                    None,
                    format!(
                        "enumeration value {v} of value reference {} is beyond Int32",
                        vrs[i]
                    ),
                )
            })?;
        }
        Ok(())
    }

    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), HostError> {
        let (g32, s32, g64, s64) = match &self.fmu.backend {
            Backend::V2(api) => return self.set("fmi2SetInteger", api.set_integer, vrs, values),
            Backend::V3 { api, .. } => (api.get_int32, api.set_int32, api.get_int64, api.set_int64),
        };
        self.same_length("fmi3SetInt32", vrs.len(), values.len())?;
        let slots = self.slots("fmi3SetInt32", vrs, &[Ty::Int32, Ty::Int64])?;
        let (i32s, i64s): (Vec<usize>, Vec<usize>) =
            (0..slots.len()).partition(|&i| slots[i].ty == Ty::Int32);
        let pick = |idx: &[usize]| idx.iter().map(|&i| slots[i]).collect::<Vec<_>>();
        let a: Vec<i32> = i32s.iter().map(|&i| values[i]).collect();
        self.set3(("fmi3GetInt32", "fmi3SetInt32"), g32, s32, &pick(&i32s), &a)?;
        let b: Vec<i64> = i64s.iter().map(|&i| i64::from(values[i])).collect();
        self.set3(("fmi3GetInt64", "fmi3SetInt64"), g64, s64, &pick(&i64s), &b)
    }

    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), HostError> {
        let (g, f) = match &self.fmu.backend {
            Backend::V2(api) => {
                let v: Vec<fmi2Boolean> = values.iter().map(|b| *b as fmi2Boolean).collect();
                return self.set("fmi2SetBoolean", api.set_boolean, vrs, &v);
            }
            Backend::V3 { api, .. } => (api.get_boolean, api.set_boolean),
        };
        let slots = self.slots("fmi3SetBoolean", vrs, &[Ty::Boolean])?;
        let v: Vec<Fmi3Boolean> = values.iter().map(|&b| u8::from(b)).collect();
        self.set3(("fmi3GetBoolean", "fmi3SetBoolean"), g, f, &slots, &v)
    }

    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [bool]) -> Result<(), HostError> {
        match &self.fmu.backend {
            Backend::V2(api) => {
                let f = api.get_boolean;
                let mut v = vec![FMI2_FALSE; vrs.len()];
                self.same_length("fmi2GetBoolean", vrs.len(), out.len())?;
                self.get("fmi2GetBoolean", f, vrs, &mut v)?;
                for (o, b) in out.iter_mut().zip(v) {
                    *o = b != FMI2_FALSE;
                }
            }
            Backend::V3 { api, .. } => {
                let f = api.get_boolean;
                self.same_length("fmi3GetBoolean", vrs.len(), out.len())?;
                let slots = self.slots("fmi3GetBoolean", vrs, &[Ty::Boolean])?;
                let mut v = vec![0u8; vrs.len()];
                self.get3("fmi3GetBoolean", f, &slots, &mut v)?;
                for (o, b) in out.iter_mut().zip(v) {
                    *o = b != 0;
                }
            }
        }
        Ok(())
    }

    /// Saves the FMU state (fmi2GetFMUstate / fmi3GetFMUState); free it with
    /// [`Instance::free_state`].
    pub fn get_state(&mut self) -> Result<FmuState, HostError> {
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        let (function, s) = match &self.fmu.backend {
            // SAFETY: `c` is this instance's live component; `state` is a local the FMU writes.
            Backend::V2(api) => ("fmi2GetFMUstate", unsafe {
                (api.get_fmu_state)(self.c, &mut state)
            }),
            // SAFETY: as above, for the live fmi3Instance.
            Backend::V3 { api, .. } => ("fmi3GetFMUState", unsafe {
                (api.get_fmu_state)(self.c, &mut state)
            }),
        };
        self.check(function, s)?;
        Ok(FmuState(state))
    }

    pub fn set_state(&mut self, state: &FmuState) -> Result<(), HostError> {
        let (function, s) = match &self.fmu.backend {
            // SAFETY: `c` is this instance's live component; `state` came from its
            // fmi2GetFMUstate and is not freed (free_state takes it by value).
            Backend::V2(api) => ("fmi2SetFMUstate", unsafe {
                (api.set_fmu_state)(self.c, state.0)
            }),
            // SAFETY: as above, fmi3GetFMUState of this live fmi3Instance.
            Backend::V3 { api, .. } => ("fmi3SetFMUState", unsafe {
                (api.set_fmu_state)(self.c, state.0)
            }),
        };
        self.check(function, s).map(drop)
    }

    pub fn free_state(&mut self, mut state: FmuState) -> Result<(), HostError> {
        let (function, s) = match &self.fmu.backend {
            // SAFETY: as in `set_state`; the state is consumed, so it cannot be used again.
            Backend::V2(api) => ("fmi2FreeFMUstate", unsafe {
                (api.free_fmu_state)(self.c, &mut state.0)
            }),
            // SAFETY: as above, for the live fmi3Instance.
            Backend::V3 { api, .. } => ("fmi3FreeFMUState", unsafe {
                (api.free_fmu_state)(self.c, &mut state.0)
            }),
        };
        self.check(function, s).map(drop)
    }

    /// Sets a variable by name from a number: Real, Integer/Enumeration (must be whole) or
    /// Boolean (0 or 1).
    pub fn set_by_name(&mut self, name: &str, value: f64) -> Result<(), HostError> {
        let (vr, kind) = self.fmu.variable(name)?;
        match kind {
            VariableKind::Real(_) => self.set_real(&[vr], &[value]),
            VariableKind::Integer(_) | VariableKind::Enumeration(_) if value.fract() == 0.0 => {
                self.set_integer(&[vr], &[value as i32])
            }
            VariableKind::Boolean(_) if value == 0.0 || value == 1.0 => {
                self.set_boolean(&[vr], &[value == 1.0])
            }
            _ => Err(self
                .fmu
                .error("set", None, format!("{name} cannot take the value {value}"))),
        }
    }

    /// A variable's value by name as a number (Integer/Enumeration codes, Boolean 0 or 1).
    pub fn get_by_name(&mut self, name: &str) -> Result<f64, HostError> {
        let (vr, kind) = self.fmu.variable(name)?;
        match kind {
            VariableKind::Real(_) => {
                let mut v = [0.0];
                self.get_real(&[vr], &mut v)?;
                Ok(v[0])
            }
            VariableKind::Integer(_) | VariableKind::Enumeration(_) => {
                let mut v = [0];
                self.get_integer(&[vr], &mut v)?;
                Ok(f64::from(v[0]))
            }
            VariableKind::Boolean(_) => {
                let mut v = [false];
                self.get_boolean(&[vr], &mut v)?;
                Ok(f64::from(u8::from(v[0])))
            }
            VariableKind::String(_) => {
                Err(self.fmu.error("get", None, format!("{name} is a String")))
            }
        }
    }

    /// The value reference of an Integer variable, by name.
    pub fn integer_ref(&self, name: &str) -> Result<u32, HostError> {
        // An Enumeration is read as an Integer too (fmi2GetInteger; FMI 3.0: fmi3GetInt64).
        match self.fmu.variable(name)? {
            (vr, VariableKind::Integer(_) | VariableKind::Enumeration(_)) => Ok(vr),
            _ => Err(self.fmu.error(
                "variable lookup",
                None,
                format!("{name} is not an Integer or Enumeration"),
            )),
        }
    }

    /// Value references of Real variables, by name.
    pub fn real_refs(&self, names: &[&str]) -> Result<Vec<u32>, HostError> {
        names
            .iter()
            .map(|n| match self.fmu.variable(n)? {
                (vr, VariableKind::Real(_)) => Ok(vr),
                _ => Err(self
                    .fmu
                    .error("variable lookup", None, format!("{n} is not a Real"))),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(status: fmi2Status, text: &str) -> LogMessage {
        LogMessage {
            status,
            category: "logStatusError".into(),
            message: text.into(),
        }
    }

    #[test]
    fn a_failing_call_reports_only_what_it_logged() {
        let kept = [
            message(fmi2Status::fmi2Error, "an earlier call's error"),
            message(fmi2Status::fmi2OK, "this call's info"),
        ];
        // The last call logged one message, no error: not the earlier call's error.
        assert_eq!(
            call_error(&kept, 1),
            "the FMU logged no error message for this call"
        );
        assert_eq!(
            call_error(&kept, 0),
            "the FMU logged no error message for this call"
        );
        // It logged both: its error is the newest error among them.
        assert_eq!(call_error(&kept, 2), "an earlier call's error");
        // More than were kept (the oldest dropped at the cap, or taken): what is there.
        assert_eq!(call_error(&kept, 50), "an earlier call's error");
        let two = [
            message(fmi2Status::fmi2Error, "first"),
            message(fmi2Status::fmi2Fatal, "second"),
        ];
        assert_eq!(call_error(&two, 2), "second");
    }
}
