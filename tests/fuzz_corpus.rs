//! The fuzz targets' short form (what CI runs; `fuzz/campaign.sh` is the long one): every file of
//! `fuzz/corpus/<target>/` and `fuzz/regressions/<target>/` through the target's reader, which
//! must answer — accept or refuse — without a panic and within a second. Regressions are inputs
//! a campaign once broke a reader with; each is named after what it broke.

use std::path::Path;
use std::time::{Duration, Instant};

fn files(dir: &Path) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<_> = entries.map(|e| e.unwrap().path()).collect();
    out.sort();
    out
}

#[test]
fn every_corpus_and_regression_input_is_answered_quickly_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut accepted = 0;
    for (name, target) in mrmap::fuzzing::TARGETS {
        let seeds = files(&root.join("corpus").join(name));
        assert!(!seeds.is_empty(), "{name}: no seed corpus");
        let mut seeds_accepted = 0;
        for file in seeds
            .iter()
            .chain(&files(&root.join("regressions").join(name)))
        {
            let data = std::fs::read(file).unwrap();
            let started = Instant::now();
            let ok = std::panic::catch_unwind(|| target(&data))
                .unwrap_or_else(|_| panic!("{name}: {} panicked", file.display()));
            let took = started.elapsed();
            assert!(
                took < Duration::from_secs(1),
                "{name}: {} took {took:?}",
                file.display()
            );
            if ok && seeds.contains(file) {
                seeds_accepted += 1;
            }
        }
        // A corpus the reader refuses whole would fuzz only its first error path.
        assert!(seeds_accepted > 0, "{name}: every seed refused");
        accepted += seeds_accepted;
    }
    assert!(accepted >= 8);
}
