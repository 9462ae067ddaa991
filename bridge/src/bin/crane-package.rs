//! `crane-package`: builds the release FMU library and writes `target/fmu/CraneAirship.fmu`.

use std::path::PathBuf;
use std::process::ExitCode;

use crane_bridge::package::{build_library, default_fmu_path, write_fmu};

fn main() -> ExitCode {
    let out = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(default_fmu_path);
    if out.as_os_str() == "--help" || out.as_os_str() == "-h" {
        println!("Usage: crane-package [OUT.fmu]\n\nBuilds the release FMU library (cargo build --release -p fmu) and writes the\nFMI 2.0 Co-Simulation archive, by default {}.", default_fmu_path().display());
        return ExitCode::SUCCESS;
    }
    match build_library().and_then(|lib| write_fmu(&lib, &out)) {
        Ok(()) => {
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("crane-package: error: {e}");
            ExitCode::from(2)
        }
    }
}
