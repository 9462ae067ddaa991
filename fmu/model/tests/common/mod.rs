//! Shared helpers of the model's integration tests: the reference CSVs and a plain run loop.
#![allow(dead_code)]

use std::path::PathBuf;

use crane_model::{Outputs, Params, Simulation};

/// A CSV file of `tests/data/` (see its README for where each came from).
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn read(name: &str) -> Table {
        Table::read_labelled(name, 0).1
    }

    /// A table whose first `labels` columns are text (a row's labels, returned apart; the
    /// header keeps only the numeric columns' names).
    pub fn read_labelled(name: &str, labels: usize) -> (Vec<Vec<String>>, Table) {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/data")
            .join(name);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap()
            .split(',')
            .skip(labels)
            .map(str::to_owned)
            .collect();
        let (names, rows) = lines
            .map(|l| {
                let mut it = l.split(',');
                let names = it.by_ref().take(labels).map(str::to_owned).collect();
                (names, it.map(|v| v.parse().unwrap()).collect())
            })
            .unzip();
        (names, Table { header, rows })
    }

    pub fn column(&self, name: &str) -> Vec<f64> {
        let j = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[j]).collect()
    }
}

/// Runs `params` for `steps` communication steps of `h`, returning the outputs at t = 0 and
/// after every step.
pub fn run(params: Params, h: f64, steps: usize) -> Vec<Outputs> {
    let mut sim = Simulation::new(params).unwrap();
    let mut out = vec![sim.outputs().unwrap()];
    for _ in 0..steps {
        sim.advance(h).unwrap();
        out.push(sim.outputs().unwrap());
    }
    out
}

pub fn max_abs(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// max_t |a − b| / max_t |b|.
pub fn rel_max_error(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    max_abs(a.iter().zip(b).map(|(x, y)| x - y)) / max_abs(b.iter().copied())
}

/// A reproducible stream of uniform numbers in [−1, 1): a 64-bit LCG (Knuth's MMIX constants)
/// from `seed`, its top 53 bits. For random test states that must be the same on every run.
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
