//! Packaging `CraneAirship.fmu`: builds the release cdylib, generates `modelDescription.xml`
//! and `documentation/index.html` from the variable table, and zips them.

mod html;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use crane_fmu::crane::Crane;
use crane_fmu::fmi2::description::model_description;
use crane_fmu::fmi2::FmuModel;
use zip::write::SimpleFileOptions;

/// The workspace root (this crate's parent folder).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("bridge/ has a parent")
        .to_path_buf()
}

/// Where cargo puts build output.
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
}

/// The default location of the packaged FMU.
pub fn default_fmu_path() -> PathBuf {
    target_dir()
        .join("fmu")
        .join(format!("{}.fmu", Crane::MODEL_NAME))
}

/// Runs `cargo build --release -p fmu --lib` and returns the built shared library.
pub fn build_library() -> Result<PathBuf, String> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--locked", "-p", "fmu", "--lib"])
        .current_dir(workspace_root())
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !status.success() {
        return Err(format!("cargo build of the FMU library failed ({status})"));
    }
    let lib = target_dir().join("release").join("libcrane_fmu.so");
    if lib.is_file() {
        Ok(lib)
    } else {
        Err(format!("{} was not built", lib.display()))
    }
}

/// The highest `GLIBC_x.y` symbol version the binary references: the oldest glibc it runs on.
pub fn minimum_glibc(binary: &[u8]) -> String {
    let mut best = (2u32, 0u32);
    let pat = b"GLIBC_2.";
    let mut i = 0;
    while let Some(pos) = binary[i..].windows(pat.len()).position(|w| w == pat) {
        let start = i + pos + pat.len();
        let digits: String = binary[start..]
            .iter()
            .take_while(|b| b.is_ascii_digit() || **b == b'.')
            .map(|b| *b as char)
            .collect();
        let mut parts = digits.split('.').filter_map(|p| p.parse::<u32>().ok());
        if let Some(minor) = parts.next() {
            let patch = parts.next().unwrap_or(0);
            best = best.max((minor, patch));
        }
        i = start;
    }
    if best.1 == 0 {
        format!("2.{}", best.0)
    } else {
        format!("2.{}.{}", best.0, best.1)
    }
}

/// Writes the FMU archive from a built library.
pub fn write_fmu(library: &Path, out: &Path) -> Result<(), String> {
    let md = model_description::<Crane>()?;
    let xml = md.to_xml().map_err(|e| e.to_string())?;
    let binary = std::fs::read(library).map_err(|e| format!("{}: {e}", library.display()))?;
    let doc = html::documentation(&md, &minimum_glibc(&binary));
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let tmp = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let so = format!("binaries/linux64/{}.so", Crane::MODEL_NAME);
    let entries: [(&str, &[u8]); 3] = [
        ("modelDescription.xml", xml.as_bytes()),
        (&so, &binary),
        ("documentation/index.html", doc.as_bytes()),
    ];
    for (name, data) in entries {
        let o = if name.ends_with(".so") {
            opts.unix_permissions(0o755)
        } else {
            opts
        };
        zip.start_file(name, o).map_err(|e| e.to_string())?;
        zip.write_all(data).map_err(|e| e.to_string())?;
    }
    zip.finish().map_err(|e| e.to_string())?;
    // Renamed into place only when complete: a failed run never leaves a broken FMU.
    std::fs::rename(&tmp, out).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(())
}
