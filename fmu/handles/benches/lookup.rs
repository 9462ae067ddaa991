//! The cost of a handle check: one lookup in a table of 64 live objects (read lock, compare,
//! `Arc` clone and drop), and the lookup plus the per-object `try_lock` that the FMI layers
//! take on every call. Figures: docs/reliability.md, Handles.

use std::hint::black_box;
use std::sync::{Arc, Mutex};

use criterion::{criterion_group, criterion_main, Criterion};
use handles::Registry;

static TABLE: Registry<Arc<Mutex<u64>>> = Registry::new(1);

fn bench(c: &mut Criterion) {
    let handles: Vec<usize> = (0..64)
        .map(|i| TABLE.insert(Arc::new(Mutex::new(i))).unwrap().raw())
        .collect();
    let h = handles[17];
    c.bench_function("registry lookup (get + Arc drop)", |b| {
        b.iter(|| black_box(TABLE.get(black_box(h))).is_some())
    });
    c.bench_function("registry lookup + try_lock", |b| {
        b.iter(|| {
            let entry = TABLE.get(black_box(h)).unwrap();
            let guard = entry.try_lock().unwrap();
            black_box(*guard)
        })
    });
    c.bench_function("registry lookup of a dead handle", |b| {
        let dead = TABLE.insert(Arc::new(Mutex::new(0))).unwrap().raw();
        TABLE.remove(dead);
        b.iter(|| black_box(TABLE.get(black_box(dead))).is_none())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
