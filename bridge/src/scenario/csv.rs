//! One CSV file per run: `time` and every output of the model's table, by its public name.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crane_fmu::model::OUTPUTS;

use super::Run;

/// Writes `<dir>/scenario_<variant>.csv` (full precision, `%.17g`-like shortest round-trip
/// formatting) and returns its path.
pub fn write_csv(dir: &Path, run: &Run) -> std::io::Result<PathBuf> {
    let path = dir.join(format!("scenario_{}.csv", run.variant.name()));
    let mut w = BufWriter::new(std::fs::File::create(&path)?);
    write!(w, "time")?;
    for o in OUTPUTS {
        write!(w, ",{}", o.name)?;
    }
    writeln!(w)?;
    for out in &run.outputs {
        // Rust's `{:e}` prints the shortest text that reads back to the same double.
        write!(w, "{:e}", out.time)?;
        for o in OUTPUTS {
            write!(w, ",{:e}", (o.get)(out))?;
        }
        writeln!(w)?;
    }
    w.flush()?;
    Ok(path)
}
