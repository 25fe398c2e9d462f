//! Stable-Rust randomized check of parse → normalize → validate → compile (the invariants of
//! `validate::fuzz_check_one`, shared with the cargo-fuzz target in `core/fuzz`). A seeded
//! xorshift mutates the fuzz seeds; the default run is short, `GUIDEFETCH_FUZZ_SECS=600 cargo
//! test --release --test plan_fuzz_smoke -- --ignored` runs the long version.
// Tests: a failed unwrap is the failure report.
#![allow(clippy::unwrap_used)]
use std::time::{Duration, Instant};

use guidefetch_core::validate::fuzz_check_one;

const SEEDS: [&str; 6] = [
    include_str!("../fuzz/seeds/home_parallel.json"),
    include_str!("../fuzz/seeds/home_sequential.json"),
    include_str!("../fuzz/seeds/fenced.txt"),
    include_str!("../fuzz/seeds/aliases.json"),
    include_str!("../fuzz/seeds/two.txt"),
    include_str!("../fuzz/seeds/array.json"),
];
const TOKENS: [&str; 16] = ["{", "}", "[", "]", "\"", ",", ":", "1", "1.5", "1e400", "\\u00", "```json", "\u{201c}", "null", "-", "\u{ff}"];

struct XorShift(u64);
impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut XorShift, mut data: Vec<u8>) -> Vec<u8> {
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(data.len() + 1);
        match rng.below(5) {
            0 if !data.is_empty() => {
                let i = at.min(data.len() - 1);
                data[i] ^= 1 << rng.below(8);
            }
            1 if at < data.len() => {
                let n = rng.below(8).min(data.len() - at);
                data.drain(at..at + n);
            }
            2 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                data.splice(at..at, t.iter().copied());
            }
            3 => data.truncate(at),
            _ => {
                let other = SEEDS[rng.below(SEEDS.len())].as_bytes();
                let s = rng.below(other.len());
                let e = s + rng.below(other.len() - s);
                data.splice(at..at, other[s..e].iter().copied());
            }
        }
    }
    data
}

fn run(budget: Duration, max_inputs: u64) -> u64 {
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let t0 = Instant::now();
    let mut n = 0u64;
    while n < max_inputs && t0.elapsed() < budget {
        let seed = SEEDS[rng.below(SEEDS.len())].as_bytes().to_vec();
        fuzz_check_one(&mutate(&mut rng, seed));
        n += 1;
    }
    n
}

#[test]
fn randomized_inputs_keep_invariants() {
    let n = run(Duration::from_secs(20), 2_000);
    assert!(n >= 200, "only {n} inputs ran");
}

#[test]
#[ignore = "long run; set GUIDEFETCH_FUZZ_SECS"]
fn long_randomized_run() {
    let secs: u64 = std::env::var("GUIDEFETCH_FUZZ_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(600);
    let n = run(Duration::from_secs(secs), u64::MAX);
    println!("plan_fuzz_smoke: {n} inputs in {secs} s, no invariant broken");
}
