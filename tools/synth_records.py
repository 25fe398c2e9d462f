#!/usr/bin/env python3
"""Generate realistic *synthetic* run records (docs/ARCHITECTURE.md "Run record", schema 1).

For developing and testing ``guidefetch.analysis`` before real runs exist. The design follows
the paper's experiment: 3 scenes × 30 seeds × {scripted, online} × {sequential, parallel} =
360 episodes. The outcome of a (scene, seed, schedule) case is drawn once and shared by both
provenances (normalized plans give identical controller inputs), except for ``--invalid-online``
online episodes whose plan fails validation (``plan.invalid``, never simulated, makespan null).
Failures stop at the hold gate (``hold.grasp_reference``, ``hold.tilt``, ``hold.final_contact``),
as in the paper's taxonomy. Makespans and route lengths are drawn around the paper's Table 2.

Usage: python tools/synth_records.py runs/synthetic [--seed N] [--seeds 30] [--invalid-online 4]
Every record says ``"code_version": "synthetic"``; these numbers are not results.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from guidefetch import PROVENANCES, SCENES, SCHEDULES, _core
from guidefetch.vocab import ROUTES, Gate

STATIONS = {  # scene -> (pickup station g_p, final station g_f)
    "home": ("kitchen_counter", "sofa_seat"),
    "supermarket": ("coffee_stand", "checkout_bench"),
    "hospital": ("nurse_station", "ward_bed"),
}
# route lengths (m) of the registered routes, and mean makespans (s) per schedule
ROUTES_M = {
    "home": {"fetcher.start_final": 7.0, "fetcher.final_pickup": 7.5, "fetcher.pickup_final": 7.55,
             "guider.start_final": 9.0, "fetcher.start_pickup": 8.4},
    "supermarket": {"fetcher.start_final": 4.8, "fetcher.final_pickup": 5.0, "fetcher.pickup_final": 5.06,
                    "guider.start_final": 6.2, "fetcher.start_pickup": 5.5},
    "hospital": {"fetcher.start_final": 27.0, "fetcher.final_pickup": 20.0, "fetcher.pickup_final": 21.25,
                 "guider.start_final": 10.35, "fetcher.start_pickup": 9.0},
}
MAKESPAN_S = {"home": (114.0, 69.0), "supermarket": (84.0, 68.0), "hospital": (281.0, 144.0)}
SUCCESS_P = 0.80
# first failed gate of a failure, with weights (the paper's 19 / 15 / 3)
FAIL_GATES = ((Gate.HOLD_GRASP_REFERENCE, 19), (Gate.HOLD_TILT, 15), (Gate.HOLD_FINAL_CONTACT, 3))
GATES = json.loads(_core.gate_config_json())   # the executor's defaults, the records' config.gates
SEGMENTS = ROUTES


def _plan(scene: str, schedule: str) -> dict:
    pickup, final = STATIONS[scene]
    if schedule == "sequential":
        acts = [(1, "fetcher", "move", final, {}), (2, "fetcher", "move", pickup, {}),
                (3, "fetcher", "grasp", "handled_cup", {}),
                (4, "fetcher", "carry", "handled_cup", {"destination": final})]
    else:
        acts = [(1, "guider", "navigate", final, {}), (1, "fetcher", "move", pickup, {}),
                (2, "fetcher", "grasp", "handled_cup", {}),
                (3, "fetcher", "carry", "handled_cup", {"destination": final})]
    return {"actions": [{"step": s, "robot": r, "skill": k, "target": t, "params": p}
                        for s, r, k, t, p in acts]}


def _case(rng: np.random.Generator, scene: str, schedule: str) -> dict:
    """Outcome and measurements of one simulated (scene, seed, schedule) case."""
    seq = schedule == "sequential"
    routes = {k: v * (1.0 + rng.normal(0.0, 0.01)) for k, v in ROUTES_M[scene].items()}
    success = bool(rng.random() < SUCCESS_P)
    gate = None
    failed: list[str] = []
    peak = rng.normal(0.068, 0.003)
    retained = peak - abs(rng.normal(0.006, 0.002))
    lift = {"peak_rise_m": peak, "retained_rise_m": retained,
            "contact_fraction": float(rng.uniform(min(1.0, GATES["hold_contact_fraction_min"] + 0.05), 1.0)),
            "final_contact": True,
            "min_separation_m": float(rng.uniform(0.03, 0.06)),
            "max_tilt_deg": float(rng.uniform(2.0, 0.7 * GATES["tilt_max_deg"])),
            "max_grasp_ref_distance_m": float(rng.uniform(0.02, 0.5 * GATES["grasp_ref_distance_max_m"]))}
    if not success:
        names = [g for g, _ in FAIL_GATES]
        weights = np.array([w for _, w in FAIL_GATES], dtype=float)
        gate = str(rng.choice(names, p=weights / weights.sum()))
        failed = [gate]
        if gate == Gate.HOLD_GRASP_REFERENCE:
            ref = GATES["grasp_ref_distance_max_m"]
            lift["max_grasp_ref_distance_m"] = float(rng.uniform(1.04 * ref, 1.6 * ref))
        elif gate == Gate.HOLD_TILT:
            lift["max_tilt_deg"] = float(rng.uniform(GATES["tilt_max_deg"] + 0.5, GATES["tilt_max_deg"] + 13.0))
        else:
            lift["final_contact"] = False
            lift["contact_fraction"] = float(rng.uniform(0.5 * GATES["hold_contact_fraction_min"],
                                                         GATES["hold_contact_fraction_min"] - 0.02))
            if rng.random() < 2 / 3:  # the paper: two of three also exceed tilt
                lift["max_tilt_deg"] = float(rng.uniform(GATES["tilt_max_deg"] + 0.5, GATES["tilt_max_deg"] + 8.0))
                failed.append(Gate.HOLD_TILT.value)
    used = (["fetcher.start_final", "fetcher.final_pickup", "fetcher.pickup_final"] if seq
            else ["guider.start_final", "fetcher.start_pickup", "fetcher.pickup_final"])
    if not success:
        used.remove("fetcher.pickup_final")  # the episode ends at the hold gate, before carry
    segments = {k: (float(routes[k]) if k in used else None) for k in SEGMENTS}
    guider = segments["guider.start_final"]
    fetcher = sum(v for k, v in segments.items() if v is not None and k.startswith("fetcher."))
    mean_seq, mean_par = MAKESPAN_S[scene]
    makespan = float((mean_seq if seq else mean_par) * (1.0 + rng.normal(0.0, 0.07)))
    grasp_s = float(rng.uniform(18.0, 26.0))
    return {"success": success, "gate": gate, "failed": failed, "lift": lift, "segments": segments,
            "paths": {"guider": guider, "fetcher": fetcher, "total": fetcher + (guider or 0.0)},
            "makespan": makespan, "grasp_s": grasp_s}


def _actions(plan: dict, case: dict, schedule: str) -> tuple[list[dict], float]:
    """Action transitions with sim timestamps; returns them and the simulated time."""
    T, g = case["makespan"], case["grasp_s"]
    ok = case["success"]
    carry_s = 0.35 * (T - g) if schedule == "parallel" else 0.3 * (T - g)
    t_grasp = T - carry_s - g
    if schedule == "sequential":
        t1 = 0.5 * t_grasp
        spans = [(0.0, t1), (t1, t_grasp), (t_grasp, t_grasp + g), (t_grasp + g, T)]
    else:
        spans = [(0.0, 0.8 * T), (0.0, t_grasp), (t_grasp, t_grasp + g), (t_grasp + g, T)]
    out = []
    for i, (a, (s, e)) in enumerate(zip(plan["actions"], spans)):
        state = "succeeded"
        if not ok and a["skill"] == "grasp":
            state, e = "failed", s + g
        elif not ok and a["skill"] == "carry":
            state, s, e = "pending", None, None
        out.append({"id": f"a{i}", "step": a["step"], "robot": a["robot"], "skill": a["skill"],
                    "target": a["target"], "state": state, "start_s": s, "end_s": e})
    end = T if ok else t_grasp + g
    return out, float(end)


def _record(scene: str, seed: int, prov: str, schedule: str, case: dict | None, rng) -> dict:
    """One record; ``case is None`` makes a plan-invalid online episode."""
    plan = _plan(scene, schedule)
    raw = json.dumps(plan) if prov == "online" else None
    invalid = case is None
    llm = None
    if prov == "online":
        prompt = f"[template {seed % 4}] {scene} {schedule}: guide the person, fetch the cup"
        bad = '{"actions": [{"step": 1, "robot": "fetcher", "skill": "fly"}]}'
        llm = {"model": "frob/qwen3.5-instruct:4b", "endpoint": "http://127.0.0.1:11434/v1",
               "client": "openai-compatible", "prompt": prompt,
               "prompt_sha256": hashlib.sha256(prompt.encode()).hexdigest(),
               "template_id": f"{schedule[:3]}-{seed % 4}",
               "attempts": [{"raw_response": bad if invalid else raw, "latency_s": float(rng.uniform(1.5, 4.0)),
                             "prompt_tokens": int(rng.integers(600, 700)),
                             "completion_tokens": int(rng.integers(120, 200)), "finish_reason": "stop",
                             "outcome": "rejected" if invalid else "accepted",
                             "errors": [{"rule": "skill.unknown", "message": "skill 'fly' is not registered"}]
                             if invalid else []}],
               "fallback": False, "replay": False}
        if invalid:
            raw = bad
    base = {"schema_version": 1, "episode_id": f"{scene}-s{seed:02d}-{prov}-{schedule}",
            "scene": scene, "seed": seed, "provenance": prov, "schedule": schedule, "backend": "cpu",
            "perturbation": {"start_offset_m": float(rng.uniform(0, 0.01)),
                             "object_dx_m": float(rng.uniform(-0.0015, 0.0015)),
                             "object_yaw_deg": float(rng.uniform(-0.5, 0.5)),
                             "object_mass_kg": float(rng.uniform(0.005, 0.00525))},
            "config": {"gates": GATES, "controller": {"ik_damping": 0.05}, "sim": {"dt_s": 0.005}},
            "timings": {"wall_s": float(rng.uniform(20, 60)), "plan_s": float(rng.uniform(0.001, 0.01))},
            "code_version": "synthetic"}
    if invalid:
        return base | {
            "plan": {"raw": raw, "normalized": None,
                     "validation": {"accepted": False,
                                    "errors": [{"rule": "skill.unknown", "message": "skill 'fly' is not registered"}]},
                     "levels": [], "agreement_with_scripted": False},
            "llm": llm, "actions": [],
            "terminal": {k: False for k in ("b_visit", "b_pickup", "b_grasp", "b_lift", "b_retain", "b_delivery")},
            "success": False, "first_failed_gate": Gate.PLAN_INVALID.value, "failed_checks": [Gate.PLAN_INVALID.value],
            "makespan_s": None, "sim_time_s": 0.0, "lift": None,
            "paths_m": {"guider": None, "fetcher": 0.0, "total": 0.0},
            "segments_m": {k: None for k in SEGMENTS}}
    assert case is not None, "a valid plan's episode has a drawn case"
    actions, sim_time = _actions(plan, case, schedule)
    ok = case["success"]
    return base | {
        "plan": {"raw": raw, "normalized": plan, "validation": {"accepted": True, "errors": []},
                 "levels": [[a["id"] for a in actions if a["step"] == s] for s in sorted({a["step"] for a in actions})],
                 "agreement_with_scripted": True if prov == "online" else None},
        "llm": llm, "actions": actions,
        "terminal": {"b_visit": True, "b_pickup": True, "b_grasp": True, "b_lift": True,
                     "b_retain": ok, "b_delivery": ok},
        "success": ok, "first_failed_gate": case["gate"], "failed_checks": case["failed"],
        "makespan_s": case["makespan"] if ok else None, "sim_time_s": sim_time,
        "lift": case["lift"], "paths_m": case["paths"], "segments_m": case["segments"]}


def generate_records(seed: int = 0, n_seeds: int = 30, invalid_online: int = 4) -> list[dict]:
    """All synthetic records, in (scene, seed, provenance, schedule) order."""
    rng = np.random.default_rng(seed)
    cases = {(sc, s, sch): _case(rng, sc, sch) for sc in SCENES for s in range(n_seeds) for sch in SCHEDULES}
    keys = [(sc, s, sch) for sc in SCENES for s in range(n_seeds) for sch in SCHEDULES]
    pick = rng.choice(len(keys), size=min(invalid_online, len(keys)), replace=False)
    invalid = {keys[i] for i in pick}
    out = []
    for sc in SCENES:
        for s in range(n_seeds):
            for prov in PROVENANCES:
                for sch in SCHEDULES:
                    case = None if (prov == "online" and (sc, s, sch) in invalid) else cases[(sc, s, sch)]
                    out.append(_record(sc, s, prov, sch, case, rng))
    return out


def write_records(path: Path, records: list[dict]) -> Path:
    """Write ``records`` as ``path/records.jsonl`` (``path`` is a run folder)."""
    path.mkdir(parents=True, exist_ok=True)
    f = path / "records.jsonl"
    f.write_text("".join(json.dumps(r, allow_nan=False) + "\n" for r in records), encoding="utf-8")
    return f


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="run folder to write records.jsonl into")
    ap.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    ap.add_argument("--seeds", type=int, default=30, help="seeds per scene (default 30)")
    ap.add_argument("--invalid-online", type=int, default=4, help="plan-invalid online episodes (default 4)")
    args = ap.parse_args(argv)
    recs = generate_records(args.seed, args.seeds, args.invalid_online)
    f = write_records(args.run_dir, recs)
    print(f"wrote {len(recs)} synthetic records to {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
