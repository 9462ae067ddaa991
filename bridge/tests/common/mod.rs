//! The packaged FMU the host tests drive: `$CRANE_FMU`, else `target/fmu/CraneAirship.fmu`,
//! packaged (release build) on first use if it is not there.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

use crane_bridge::package::{build_library, default_fmu_path, write_fmu};

pub fn packaged_fmu() -> PathBuf {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        if let Some(p) = std::env::var_os("CRANE_FMU") {
            return PathBuf::from(p);
        }
        let path = default_fmu_path();
        if !path.exists() {
            let lib = build_library().expect("build the FMU library");
            write_fmu(&lib, &path).expect("package the FMU");
        }
        path
    })
    .clone()
}
