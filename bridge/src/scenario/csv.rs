//! One CSV file per run: `time` and every output of the model's table, by its public name.

use crane_model::Enumerated;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::Run;

/// Writes `<dir>/scenario_<variant>.csv` (`scenario_<case>_<variant>.csv` for a case's run)
/// and returns its path.
pub fn write_csv(dir: &Path, run: &Run) -> std::io::Result<PathBuf> {
    let path = dir.join(match &run.case {
        Some(c) => format!("scenario_{c}_{}.csv", run.variant.name()),
        None => format!("scenario_{}.csv", run.variant.name()),
    });
    write_table(&path, &run.columns, &run.rows)?;
    Ok(path)
}

/// Writes a header line and the rows at full precision: Rust's `{:e}` prints the shortest text
/// that reads back to the same double. The file appears whole or not at all
/// ([`crate::atomic`]): a crash while it is written leaves at most `<name>.tmp`, never a
/// truncated CSV under the final name.
pub fn write_table(path: &Path, columns: &[String], rows: &[Vec<f64>]) -> std::io::Result<()> {
    crate::atomic::write_with(path, |w| {
        writeln!(w, "{}", columns.join(","))?;
        for row in rows {
            let text: Vec<String> = row.iter().map(|v| format!("{v:e}")).collect();
            writeln!(w, "{}", text.join(","))?;
        }
        Ok(())
    })
}
