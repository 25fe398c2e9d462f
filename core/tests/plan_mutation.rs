//! The 32-mutant validator test of paper §5.2.
// Tests: a failed unwrap is the failure report.
#![allow(clippy::unwrap_used)]
use guidefetch_core::mutate::{mutant_specs, mutation_test, Edit, CATEGORIES};
use guidefetch_core::plan::scripted_plan;
use guidefetch_core::registry::Registry;
use serde_json::Value;

#[test]
fn counts_per_category_match_the_paper() {
    let specs = mutant_specs();
    assert_eq!(specs.len(), 32);
    for (cat, n) in CATEGORIES {
        assert_eq!(specs.iter().filter(|s| s.category == cat).count(), n, "{cat}");
    }
}

/// Number of leaf fields that differ between two action lists of equal length.
fn changed_fields(a: &Value, b: &Value) -> usize {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter()
                .map(|k| match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => changed_fields(p, q),
                    _ => 1,
                })
                .sum()
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x.iter().zip(y).map(|(p, q)| changed_fields(p, q)).sum(),
        _ => usize::from(a != b),
    }
}

#[test]
fn every_mutant_is_a_single_edit() {
    let reg = Registry::get("home").unwrap();
    for s in mutant_specs() {
        let control = serde_json::to_value(scripted_plan(reg, s.schedule)).unwrap();
        let m = s.edit.apply(&control);
        let (ca, ma) = (control["actions"].as_array().unwrap(), m["actions"].as_array().unwrap());
        match &s.edit {
            Edit::Remove(_) => assert_eq!(ma.len() + 1, ca.len()),
            Edit::Duplicate(i) => {
                assert_eq!(ma.len(), ca.len() + 1);
                assert_eq!(ma[*i], ma[*i + 1]);
            }
            Edit::Set(..) => assert_eq!(changed_fields(&control, &m), 1, "{:?}", s.edit),
        }
        assert_eq!(s.category == "inventory", matches!(s.edit, Edit::Remove(_) | Edit::Duplicate(_)));
    }
}

#[test]
fn controls_accepted_and_all_mutants_rejected() {
    let r = mutation_test().unwrap();
    assert_eq!(r.controls.len(), 2);
    assert!(r.controls.iter().all(|c| c.accepted && c.errors.is_empty()));
    assert_eq!(r.summary.mutants, 32);
    for m in &r.mutants {
        assert!(m.rejected && !m.rules.is_empty(), "{m:?}");
    }
    assert_eq!(r.summary.rejected, 32);
    assert!(r.passed());
    let ids: std::collections::BTreeSet<&str> = r.mutants.iter().map(|m| m.id.as_str()).collect();
    assert_eq!(ids.len(), 32, "mutant ids are unique");
}

#[test]
fn kill_matrix_names_the_category_rule() {
    let r = mutation_test().unwrap();
    let expect = |cat: &str| -> &[&str] {
        match cat {
            "inventory" => &["inventory.count"],
            "structure" => &["schedule.structure"],
            "target" => &["target.unregistered", "target.kind", "carry.destination"],
            "capability" => &["capability.skill"],
            "identity" => &["object.identity"],
            _ => unreachable!(),
        }
    };
    for m in &r.mutants {
        assert!(m.rules.iter().any(|x| expect(&m.category).contains(&x.as_str())), "{} fired {:?}", m.id, m.rules);
    }
}
