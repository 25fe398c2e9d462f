//! parse + normalize + validate + compile throughput (plans/s) on raw model-like text, per schedule.
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use guidefetch_core::plan::{scripted_plan, Schedule};
use guidefetch_core::registry::Registry;
use guidefetch_core::validate::check_text;

fn bench(c: &mut Criterion) {
    let reg = Registry::get("home").expect("home registry");
    let mut g = c.benchmark_group("plan");
    g.throughput(Throughput::Elements(1));
    for s in Schedule::ALL {
        let pretty = serde_json::to_string_pretty(&scripted_plan(reg, s)).expect("plan serializes");
        let fenced = format!("Sure, here is the plan:\n```json\n{pretty}\n```\n");
        let compact = scripted_plan(reg, s).to_json();
        for (name, text) in [("compact", compact), ("fenced", fenced)] {
            g.bench_function(format!("parse_validate_compile/{s}/{name}"), |b| {
                b.iter(|| {
                    // check_text = extract + schema + normalize + validate + compile (levels).
                    let o = check_text(black_box(&text), reg, s);
                    assert!(o.accepted && o.levels.is_some());
                    black_box(o)
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
