//! Replays the fuzz regression inputs (`core/tests/fuzz_regressions/*`, crashes found by fuzzing)
//! and the fuzz seeds through the fuzz target's invariants (`validate::fuzz_check_one`); an input
//! that panics again fails with its file name.
// Tests: a failed unwrap is the failure report.
#![allow(clippy::unwrap_used)]
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use guidefetch_core::validate::fuzz_check_one;

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().map_or(true, |x| x != "md"))
        .collect();
    out.sort();
    out
}

fn replay(files: &[PathBuf]) -> Vec<String> {
    files
        .iter()
        .filter_map(|p| {
            let data = fs::read(p).unwrap();
            catch_unwind(AssertUnwindSafe(|| fuzz_check_one(&data))).err().map(|_| p.display().to_string())
        })
        .collect()
}

#[test]
fn fuzz_regression_inputs_no_longer_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = inputs(&root.join("tests/fuzz_regressions"));
    let n_regressions = files.len();
    files.extend(inputs(&root.join("fuzz/seeds")));
    let failed = replay(&files);
    eprintln!("replayed {n_regressions} fuzz regression inputs and {} seeds", files.len() - n_regressions);
    assert!(failed.is_empty(), "inputs that still panic or break an invariant: {failed:?}");
}

/// The full libFuzzer corpus when it is on disk (it is not committed): `cargo test --test
/// fuzz_regressions -- --ignored`.
#[test]
#[ignore = "needs the local libFuzzer corpus core/fuzz/corpus/parse_validate"]
fn fuzz_corpus_replays_cleanly() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/parse_validate");
    let files = inputs(&dir);
    let failed = replay(&files);
    eprintln!("replayed {} corpus inputs", files.len());
    assert!(failed.is_empty(), "{failed:?}");
}
