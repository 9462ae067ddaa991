//! One CSV file per run: `time` and every output of the model's table, by its public name.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::Run;

/// Writes `<dir>/scenario_<variant>.csv` (full precision, `%.17g`-like shortest round-trip
/// formatting) and returns its path.
pub fn write_csv(dir: &Path, run: &Run) -> std::io::Result<PathBuf> {
    let path = dir.join(format!("scenario_{}.csv", run.variant.name()));
    let mut w = BufWriter::new(std::fs::File::create(&path)?);
    writeln!(w, "{}", run.columns.join(","))?;
    for row in &run.rows {
        // Rust's `{:e}` prints the shortest text that reads back to the same double.
        let text: Vec<String> = row.iter().map(|v| format!("{v:e}")).collect();
        writeln!(w, "{}", text.join(","))?;
    }
    w.flush()?;
    Ok(path)
}
