//! Replacing a file so that a crash at any moment (a `kill -9`, a power cut) leaves either the
//! old complete version or the new complete one, never a mix or a truncated file: the new
//! content goes to a temporary file in the same directory (a rename is atomic only within one
//! file system), which is flushed to the disk (fsync) before it is renamed over the old name,
//! and then the directory is flushed too, so that the rename itself survives a power cut. Every
//! file the bridge writes for a later start or a reader goes through [`write_with`]: the saved
//! parameters, the signing timestamp, the run CSVs (docs/reliability.md, "Crash safety").

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The temporary file `path`'s new content is written to: `<name>.tmp` beside it. The name is
/// fixed, so a crash leaves at most one per file, and the next write replaces it; its suffix
/// marks it as incomplete for anyone looking into the directory.
pub fn temporary(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Replaces `path` with `bytes` (see the module's docs).
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_with(path, |w| w.write_all(bytes))
}

/// Replaces `path` with what `fill` writes (see the module's docs). An error of `fill`, of the
/// flush or of the rename leaves the old file as it was and removes the temporary one.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    replace(path, fill, |_| Ok(()))
}

/// [`write_with`] with a step between the flushed temporary file and the rename (the tests put
/// a failure there).
fn replace(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
    before_rename: impl FnOnce(&Path) -> io::Result<()>,
) -> io::Result<()> {
    let tmp = temporary(path);
    let written = fill_flushed(&tmp, fill)
        .and_then(|()| before_rename(&tmp))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    // The rename is a change of the directory: flushed, it survives a power cut too. A file
    // system that cannot sync a directory (some refuse with EINVAL) has renamed the file all
    // the same, so that is no error.
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match File::open(dir).and_then(|d| d.sync_all()) {
        Err(e) if e.kind() != io::ErrorKind::InvalidInput => Err(e),
        _ => Ok(()),
    }
}

/// `tmp` created (or truncated: a temporary file left by a crash is replaced, not appended
/// to), filled, and flushed to the disk.
fn fill_flushed(
    tmp: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(tmp)?;
    let mut w = BufWriter::new(file);
    fill(&mut w)?;
    let file = w.into_inner().map_err(|e| e.into_error())?;
    // The content on the disk before the name points at it: else a power cut after the rename
    // can leave the new name with no (or part of the) data.
    file.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("crane-atomic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Only the file and, while a write is under way, its temporary file.
    fn names(dir: &Path) -> Vec<String> {
        let mut n: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        n.sort();
        n
    }

    #[test]
    fn a_write_replaces_the_file_whole_and_leaves_no_temporary_file() {
        let dir = scratch("whole");
        let path = dir.join("params.toml");
        write(&path, b"old\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"old\n");
        write(&path, b"new, longer\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new, longer\n");
        write(&path, b"x").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"x", "not truncated");
        assert_eq!(names(&dir), ["params.toml"]);
        // Beside the file, named after all of it: `key.timestamp` and `key.toml` do not share
        // a temporary file (`with_extension` would give both `key.tmp`).
        assert_eq!(temporary(&path), dir.join("params.toml.tmp"));
        assert_ne!(
            temporary(&dir.join("key.timestamp")),
            temporary(&dir.join("key.toml"))
        );
        // A bare file name is in the current directory: its directory is ".".
        assert_eq!(temporary(Path::new("a.csv")), Path::new("a.csv.tmp"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failure_between_the_write_and_the_rename_leaves_the_old_file() {
        let dir = scratch("fail");
        let path = dir.join("key.timestamp");
        write(&path, b"100\n").unwrap();
        // The new content is complete and on the disk, then the rename does not happen.
        let e = replace(
            &path,
            |w| w.write_all(b"200\n"),
            |tmp| {
                assert_eq!(std::fs::read(tmp).unwrap(), b"200\n");
                Err(io::Error::other("injected"))
            },
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "injected");
        assert_eq!(std::fs::read(&path).unwrap(), b"100\n");
        assert_eq!(names(&dir), ["key.timestamp"], "the temporary file stays");
        // A failure halfway through the content: the same.
        let e = write_with(&path, |w| {
            w.write_all(b"2")?;
            Err(io::Error::other("half"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "half");
        assert_eq!(std::fs::read(&path).unwrap(), b"100\n");
        assert_eq!(names(&dir), ["key.timestamp"]);
        // A rename that fails (the name is a non-empty directory): the directory stays.
        let blocked = dir.join("blocked");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        assert!(write(&blocked, b"x").is_err());
        assert!(blocked.join("inside").is_dir());
        assert_eq!(names(&dir), ["blocked", "key.timestamp"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_crash_before_the_rename_leaves_the_old_file_and_the_next_write_succeeds() {
        let dir = scratch("crash");
        let path = dir.join("run_1.csv");
        write(&path, b"time\n0\n").unwrap();
        // A crash: the process dies with the temporary file half written, no clean-up runs
        // (a panic that unwinds past `replace` stands in for it here).
        let crashed = std::panic::catch_unwind(|| {
            let _ = replace(
                &path,
                |w| {
                    w.write_all(b"time\n0\n0.0")?;
                    w.flush()?;
                    panic!("killed")
                },
                |_| Ok(()),
            );
        });
        assert!(crashed.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"time\n0\n");
        assert_eq!(
            std::fs::read(temporary(&path)).unwrap(),
            b"time\n0\n0.0",
            "what a crash leaves: marked by its name"
        );
        // The next write replaces the left-over temporary file (not appended to it).
        write(&path, b"time\n1\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"time\n1\n");
        assert_eq!(names(&dir), ["run_1.csv"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_directory_is_an_error_and_creates_nothing() {
        let dir = scratch("missing");
        let path = dir.join("no").join("such.toml");
        assert_eq!(
            write(&path, b"x").unwrap_err().kind(),
            io::ErrorKind::NotFound
        );
        assert_eq!(names(&dir), Vec::<String>::new());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
