"""``guidefetch mutation-test [--json]``: the validator mutation test of paper §5.2 — two valid
controls and 32 single-edit mutants (10 inventory, 8 structure, 8 target, 4 capability,
2 identity), and the repair class (repair answers for three mission states, each mutant rejected
with its expected rule id). Exit 0 only if every control is accepted, all 32 mutants are rejected
and every repair mutant is killed by its expected rule.
"""
from __future__ import annotations

import argparse
import json

from guidefetch import _core


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("mutation-test", help="run the 32-mutant validator test",
                              description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print controls, mutants and summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    report = json.loads(_core.mutation_test())
    s = report["summary"]
    rep = report["repair"]
    ok = (s["controls_accepted"] == len(report["controls"]) and s["rejected"] == s["mutants"]
          and all(c["accepted"] for c in rep["controls"]) and all(m["killed"] for m in rep["mutants"]))
    if args.json:
        print(json.dumps(report))
    else:
        for c in report["controls"]:
            print(f"control {c['schedule']:<10} {'accepted' if c['accepted'] else 'REJECTED'}")
        for m in report["mutants"]:
            verdict = "rejected" if m["rejected"] else "ACCEPTED"
            print(f"{m['id']:<26} {verdict}  {', '.join(m['rules']) or '-':<60} {m['edit']}")
        cats = ", ".join(f"{k} {v['rejected']}/{v['total']}" for k, v in s["by_category"].items())
        print(f"controls accepted {s['controls_accepted']}/{len(report['controls'])}; "
              f"mutants rejected {s['rejected']}/{s['mutants']} ({cats})")
        for c in rep["controls"]:
            print(f"repair control {c['state']:<24} {'accepted' if c['accepted'] else 'REJECTED'}")
        for m in rep["mutants"]:
            verdict = "killed" if m["killed"] else "NOT KILLED"
            print(f"{m['id']:<36} {verdict:<10} expected {m['expected_rule']:<26} fired {', '.join(m['rules']) or '-'}"
                  f"  ({m['edit']})")
        accepted = sum(c['accepted'] for c in rep['controls'])
        print(f"repair class: controls accepted {accepted}/{len(rep['controls'])}; "
              f"mutants killed with their expected rule {sum(m['killed'] for m in rep['mutants'])}/"
              f"{len(rep['mutants'])}")
    return 0 if ok else 1
