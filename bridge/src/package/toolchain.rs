//! Finding the portable toolchain: `cargo-zigbuild` and a `zig` for it, as
//! `bridge/portable-toolchain.sh` installs them into `target/` (or from `CRANE_ZIGBUILD`,
//! `CRANE_ZIG`, cargo-zigbuild's own variables and `PATH`).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The script that installs the portable toolchain, relative to the workspace root.
pub const TOOLCHAIN_SCRIPT: &str = "bridge/portable-toolchain.sh";

/// cargo-zigbuild with the zig it is to use.
#[derive(Clone, Debug)]
pub struct Zigbuild {
    /// The `cargo-zigbuild` executable (run as `cargo-zigbuild zigbuild …`).
    pub cargo_zigbuild: PathBuf,
    /// Its version line, e.g. `cargo-zigbuild 0.25.0`.
    pub version: String,
    /// The variable that points cargo-zigbuild at the zig found.
    pub zig_env: (&'static str, OsString),
    /// How zig was found, e.g. `target/zig-venv/bin/python -m ziglang`.
    pub zig: String,
    /// `zig version`.
    pub zig_version: String,
}

/// One way to run zig, as cargo-zigbuild understands it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ZigCandidate {
    /// A Python with the `ziglang` package: `CARGO_ZIGBUILD_PYTHON_PATH`.
    Python(PathBuf),
    /// A zig executable: `CARGO_ZIGBUILD_ZIG_PATH`.
    Binary(PathBuf),
}

impl ZigCandidate {
    fn command(&self) -> Command {
        match self {
            ZigCandidate::Python(p) => {
                let mut c = Command::new(p);
                c.args(["-m", "ziglang"]);
                c
            }
            ZigCandidate::Binary(z) => Command::new(z),
        }
    }
    fn describe(&self) -> String {
        match self {
            ZigCandidate::Python(p) => format!("{} -m ziglang", p.display()),
            ZigCandidate::Binary(z) => z.display().to_string(),
        }
    }
    fn env(&self) -> (&'static str, OsString) {
        match self {
            ZigCandidate::Python(p) => ("CARGO_ZIGBUILD_PYTHON_PATH", p.clone().into()),
            ZigCandidate::Binary(z) => ("CARGO_ZIGBUILD_ZIG_PATH", z.clone().into()),
        }
    }
}

/// The places searched, in order, given an environment lookup and the target folder.
/// cargo-zigbuild: `$CRANE_ZIGBUILD`, else `target/tools/bin/cargo-zigbuild`, else `PATH`.
pub fn zigbuild_candidates(var: &dyn Fn(&str) -> Option<OsString>, target: &Path) -> Vec<PathBuf> {
    if let Some(p) = var("CRANE_ZIGBUILD") {
        return vec![PathBuf::from(p)];
    }
    let mut c = vec![target.join("tools").join("bin").join("cargo-zigbuild")];
    c.extend(on_path(var, "cargo-zigbuild"));
    c
}

/// zig: `$CRANE_ZIG` (an executable), else the project's `target/zig-venv` (PyPI `ziglang`),
/// else what cargo-zigbuild itself would use: `$CARGO_ZIGBUILD_PYTHON_PATH` or `python3` with
/// `ziglang`, then `$CARGO_ZIGBUILD_ZIG_PATH` or `zig` on `PATH`.
pub fn zig_candidates(var: &dyn Fn(&str) -> Option<OsString>, target: &Path) -> Vec<ZigCandidate> {
    if let Some(z) = var("CRANE_ZIG") {
        return vec![ZigCandidate::Binary(z.into())];
    }
    let mut c = vec![ZigCandidate::Python(
        target.join("zig-venv").join("bin").join("python"),
    )];
    match var("CARGO_ZIGBUILD_PYTHON_PATH") {
        Some(p) => c.push(ZigCandidate::Python(p.into())),
        None => c.extend(on_path(var, "python3").map(ZigCandidate::Python)),
    }
    match var("CARGO_ZIGBUILD_ZIG_PATH") {
        Some(z) => c.push(ZigCandidate::Binary(z.into())),
        None => c.extend(on_path(var, "zig").map(ZigCandidate::Binary)),
    }
    c
}

/// The first `name` on `$PATH`.
fn on_path(var: &dyn Fn(&str) -> Option<OsString>, name: &str) -> Option<PathBuf> {
    let path = var("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The first line of a command's standard output, if it runs and succeeds.
fn probe(mut cmd: Command) -> Option<String> {
    let out = cmd.output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .next()
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
}

/// Finds a working cargo-zigbuild and zig; `Err` says what is missing.
pub fn find(target: &Path) -> Result<Zigbuild, String> {
    let var = |k: &str| std::env::var_os(k);
    let (cargo_zigbuild, version) = zigbuild_candidates(&var, target)
        .into_iter()
        .find_map(|p| {
            let mut c = Command::new(&p);
            c.arg("--version");
            probe(c).map(|v| (p, v))
        })
        .ok_or("cargo-zigbuild not found (CRANE_ZIGBUILD, target/tools/bin, PATH)")?;
    let (zig, zig_version) = zig_candidates(&var, target)
        .into_iter()
        .find_map(|z| {
            let mut c = z.command();
            c.arg("version");
            probe(c).map(|v| (z, v))
        })
        .ok_or("zig not found (CRANE_ZIG, target/zig-venv, python3 -m ziglang, PATH)")?;
    Ok(Zigbuild {
        cargo_zigbuild,
        version,
        zig_env: zig.env(),
        zig: zig.describe(),
        zig_version,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<OsString> {
        move |k| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.into())
    }

    #[test]
    fn explicit_variables_win() {
        let t = Path::new("/w/target");
        let var = env(&[("CRANE_ZIGBUILD", "/opt/cz"), ("CRANE_ZIG", "/opt/zig")]);
        assert_eq!(zigbuild_candidates(&var, t), [PathBuf::from("/opt/cz")]);
        assert_eq!(
            zig_candidates(&var, t),
            [ZigCandidate::Binary("/opt/zig".into())]
        );
    }

    #[test]
    fn the_project_toolchain_comes_first_then_cargo_zigbuilds_own_search() {
        let t = Path::new("/w/target");
        let var = env(&[
            ("CARGO_ZIGBUILD_PYTHON_PATH", "/py/bin/python"),
            ("CARGO_ZIGBUILD_ZIG_PATH", "/z/zig"),
            ("PATH", "/nonexistent-crane-test-dir"),
        ]);
        assert_eq!(
            zigbuild_candidates(&var, t),
            [PathBuf::from("/w/target/tools/bin/cargo-zigbuild")]
        );
        assert_eq!(
            zig_candidates(&var, t),
            [
                ZigCandidate::Python("/w/target/zig-venv/bin/python".into()),
                ZigCandidate::Python("/py/bin/python".into()),
                ZigCandidate::Binary("/z/zig".into()),
            ]
        );
        assert_eq!(
            ZigCandidate::Python("/py/bin/python".into()).env(),
            ("CARGO_ZIGBUILD_PYTHON_PATH", "/py/bin/python".into())
        );
    }

    #[test]
    fn a_missing_toolchain_is_reported_not_a_panic() {
        let err = find(Path::new("/nonexistent-crane-test-dir"));
        // cargo-zigbuild may be installed on PATH on a developer machine: then zig may be too.
        if let Err(e) = err {
            assert!(e.contains("not found"), "{e}");
        }
    }
}
