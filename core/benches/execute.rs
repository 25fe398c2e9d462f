//! Executor step throughput: 360 worlds × 4 substeps per snapshot, steady state with every world
//! active and both robots evaluating route predicates each substep (the common hot path).
//! Reports time per `step`; divide by 1440 for ns per world-substep.
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use guidefetch_core::config::GateConfig;
use guidefetch_core::execute::{field, Executor, WorldSpec, NFIELD, NROUTE};

const NWORLD: usize = 360;
const NSUB: usize = 4;
const DT: f64 = 0.005;

const PAR: &str = r#"{"actions":[
  {"id":"a1","step":1,"robot":"guider","skill":"navigate","target":"F","params":{},"deps":[]},
  {"id":"a2","step":1,"robot":"fetcher","skill":"move","target":"P","params":{},"deps":[]},
  {"id":"a3","step":2,"robot":"fetcher","skill":"grasp","target":"O","params":{},"deps":["a2"]},
  {"id":"a4","step":3,"robot":"fetcher","skill":"carry","target":"O","params":{"destination":"F"},"deps":["a3"]}],
  "levels":[["a1","a2"],["a3"],["a4"]]}"#;
const SEQ: &str = r#"{"actions":[
  {"id":"s1","step":1,"robot":"fetcher","skill":"move","target":"F","params":{},"deps":[]},
  {"id":"s2","step":2,"robot":"fetcher","skill":"move","target":"P","params":{},"deps":["s1"]},
  {"id":"s3","step":3,"robot":"fetcher","skill":"grasp","target":"O","params":{},"deps":["s2"]},
  {"id":"s4","step":4,"robot":"fetcher","skill":"carry","target":"O","params":{"destination":"F"},"deps":["s3"]}],
  "levels":[["s1"],["s2"],["s3"],["s4"]]}"#;

fn bench_step(c: &mut Criterion) {
    let specs: Vec<WorldSpec> = (0..NWORLD)
        .map(|w| WorldSpec {
            plan_json: if w % 2 == 0 { PAR } else { SEQ },
            schedule: if w % 2 == 0 { "parallel" } else { "sequential" },
            pickup_id: "P",
            final_id: "F",
            object_id: "O",
        })
        .collect();
    let ends: Vec<f64> = (0..NWORLD * NROUTE).flat_map(|_| [50.0, 50.0]).collect();
    // timeouts out of reach so every world stays active for the whole measurement
    let cfg = GateConfig { navigate_timeout_s: 1e12, move_timeout_s: 1e12, episode_timeout_s: 1e12, ..GateConfig::default() };
    let mut ex = Executor::new(&specs, cfg, &ends, DT).expect("executor");
    let mut snap = vec![0.0; NWORLD * NSUB * NFIELD];
    for (i, row) in snap.chunks_mut(NFIELD).enumerate() {
        row[field::ROOT_X[0]] = (i % 7) as f64 * 0.01;
        row[field::ROOT_X[1]] = (i % 5) as f64 * 0.01;
        row[field::OBJECT_QW] = 1.0;
    }
    let mut tick = 0u64;
    let mut group = c.benchmark_group("executor");
    group.throughput(Throughput::Elements((NWORLD * NSUB) as u64));
    group.bench_function("step_360w_4sub", |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                // advance the clock (not timed): time_s must increase between snapshots
                for (i, row) in snap.chunks_mut(NFIELD).enumerate() {
                    row[field::TIME_S] = (tick * NSUB as u64 + (i % NSUB) as u64) as f64 * DT;
                }
                tick += 1;
                let t = Instant::now();
                let out = ex.step(&snap, [NWORLD, NSUB, NFIELD]).expect("step");
                std::hint::black_box(out);
                spent += t.elapsed();
            }
            spent
        })
    });
    group.finish();
    assert!(!ex.done(), "worlds must stay active during the benchmark");
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
