//! How fast the logbook adds a drop and judges a history: one record of two bearing
//! rows added (one transaction, synchronous = FULL: bound by the disk's fsync), and
//! `summaries` (every set's Miner sum, advice, trend and the condition statistic of
//! every drop on four indicators) over 2 × 1000 drops.

#[path = "../tests/support/mod.rs"]
mod support;

use amb_logbook::{DropEntry, Logbook, NewSet};
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;

/// A drop whose indicators vary a little with `k` (peers that are not all equal).
fn entry(bearing: &str, hash: &str, k: usize) -> DropEntry {
    let x = (k % 7) as f64;
    DropEntry {
        speed_rpm: 6000.0 + 100.0 * x,
        peak_load_n: Some(1500.0 + x),
        d_val: 80.0 + x,
        v_val: 5e4 + x,
        sync_time_s: Some(0.16 + 1e-3 * x),
        friction_coefficient: Some(0.1 + 1e-3 * x),
        whirl_onset_s: Some(0.3),
        whirl_frequency_hz: Some(60.0),
        whirl_direction: Some("backward".into()),
        ..support::entry(bearing, hash)
    }
}

fn fresh(tag: &str) -> (PathBuf, Logbook) {
    let p = std::env::temp_dir().join(format!(
        "amb-logbook-bench-{tag}-{}.sqlite",
        std::process::id()
    ));
    let _ = std::fs::remove_file(&p);
    let mut lb = Logbook::open(&p).unwrap();
    for (b, s) in [("a", "A1"), ("b", "B1")] {
        lb.install(&NewSet {
            max_drops: Some(5000),
            ..support::new_set(b, s)
        })
        .unwrap();
    }
    (p, lb)
}

fn bench(c: &mut Criterion) {
    let (p, mut lb) = fresh("add");
    let mut k = 0usize;
    c.bench_function("add one record (2 bearing rows, one transaction)", |b| {
        b.iter(|| {
            k += 1;
            let h = format!("h{k}");
            lb.add_record(&[entry("a", &h, k), entry("b", &h, k)])
                .unwrap()
        })
    });
    drop(lb);
    let _ = std::fs::remove_file(&p);

    let (p, mut lb) = fresh("show");
    for k in 0..1000 {
        let h = format!("h{k}");
        lb.add_record(&[entry("a", &h, k), entry("b", &h, k)])
            .unwrap();
    }
    c.bench_function("summaries of 2 sets x 1000 drops", |b| {
        b.iter(|| lb.summaries(None, false).unwrap())
    });
    drop(lb);
    let _ = std::fs::remove_file(&p);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
