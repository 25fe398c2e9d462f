"""Replanning (``--replan K``, runner/repair.py): a failed gate suspends its branch, the plan source
answers a repair request, the answer is validated against the mission state, and the executor
resumes or the episode gives up. Records keep every repair."""
from __future__ import annotations

import json

import pytest

from fake_llm_server import FakeLLMServer
from guidefetch import _core
from guidefetch.errors import ConfigError
from guidefetch.planners import FunctionPlanner, RepairRequest
from guidefetch.runner.batch import RunGroup, run_groups
from guidefetch.runner.store import Episode, RecordStore
from guidefetch.sim.control.controllers import ControllerConfig


def _run(tmp_path, eps, k, scale=1.0, name="run", **kw):
    run_groups([RunGroup(eps, tmp_path / name, scale, k)], progress=False, **kw)
    return {r["episode_id"]: r for r in RecordStore(tmp_path / name).read()}


def test_a_gripper_that_never_closes_is_repaired_k_times_then_fails(tmp_path):
    eps = [Episode("home", 0, "scripted", "parallel"), Episode("hospital", 0, "scripted", "sequential")]
    ctl = ControllerConfig(fault_gripper_never_closes=True)
    recs = _run(tmp_path, eps, 2, controller=ctl)
    for r in recs.values():
        json.loads(_core.check_record(json.dumps(r)))
        assert r["config"]["replan"] == 2 and r["config"]["observation"]["pos_sigma_m"] > 0
        assert not r["success"] and r["first_failed_gate"] == "grasp.bilateral_contact"
        reps = r["repairs"]
        assert [x["attempt"] for x in reps] == [1, 2]
        assert all(x["decision"] == "repair" and x["accepted"] and x["trigger"]["failed"][0]["skill"] == "grasp"
                   for x in reps)
        # each repair's grasp was re-aligned when its re-staging ended (a second, seeded look)
        approach = [t["time_s"] for t in r["mode_transitions"] if t["robot"] == "fetcher" and t["mode"] == "APPROACH"]
        assert [round(x["realigned_to"]["time_s"], 6) for x in reps] == [round(t, 6) for t in approach[1:]]
        assert all(x["realigned_to"] != x["trigger"]["object_observed"] for x in reps)
        grasps = [a for a in r["actions"] if a["skill"] == "grasp"]
        assert [a["state"] for a in grasps] == ["failed", "failed", "failed"]
        assert grasps[1]["id"].endswith("-r1") and grasps[2]["id"].endswith("-r2")
        # repairs start no earlier than the failure they answer; planning is off the mission clock
        assert grasps[1]["start_s"] >= grasps[0]["end_s"] and r["makespan_s"] is None
        modes = [t["mode"] for t in r["mode_transitions"] if t["robot"] == "fetcher"]
        assert modes.count("STAGE") == 3


def test_replan_zero_writes_no_repairs(tmp_path):
    eps = [Episode("home", 0, "scripted", "parallel")]
    ctl = ControllerConfig(fault_gripper_never_closes=True)
    r = _run(tmp_path, eps, 0, controller=ctl)["home-s00-scripted-parallel"]
    assert "repairs" not in r and "replan" not in r["config"] and r["first_failed_gate"] == "grasp.bilateral_contact"


def _fb(states, attempt=1):
    plan = json.loads(_core.compile_plan(_core.scripted_plan_json("home", "parallel"), "parallel"))
    return plan, {"attempt": attempt, "actions": [{"id": a["id"], "state": s} for a, s in zip(plan["actions"], states)]}


def test_validate_repair_rules_and_ids():
    plan, fb = _fb(["running", "succeeded", "failed", "pending"])
    acts = json.loads(_core.scripted_plan_json("home", "parallel"))["actions"]
    ok = json.loads(_core.validate_repair(json.dumps({"actions": acts[2:]}), json.dumps(plan), json.dumps(fb),
                                          "home", "parallel"))
    assert ok["accepted"] and ok["decision"] == "repair"
    ids = [a["id"] for a in ok["compiled"]["actions"]]
    assert ids[:2] == [a["id"] for a in plan["actions"][:2]] and all(i.endswith("-r1") for i in ids[2:])
    gave_up = json.loads(_core.validate_repair('{"actions": []}', json.dumps(plan), json.dumps(fb), "home", "parallel"))
    assert gave_up["decision"] == "give_up" and gave_up["compiled"] is None
    bad = json.loads(_core.validate_repair(json.dumps({"actions": acts[1:]}), json.dumps(plan), json.dumps(fb),
                                           "home", "parallel"))
    assert not bad["accepted"] and "repair.repeats_done" in {e["rule"] for e in bad["errors"]}


def test_mutation_test_has_the_repair_class():
    rep = json.loads(_core.mutation_test())["repair"]
    assert rep["controls"] and all(c["accepted"] for c in rep["controls"])
    assert len(rep["mutants"]) >= 8 and all(m["killed"] for m in rep["mutants"])
    assert {m["expected_rule"] for m in rep["mutants"]} >= {"repair.repeats_done", "repair.running",
                                                            "repair.not_from_state", "repair.retry_not_allowed"}


def _scripted_then(repair_fn):
    def fn(request):
        if isinstance(request, RepairRequest):
            return repair_fn(request)
        return _core.scripted_plan_json(request.scene, request.schedule)
    return fn


def test_custom_planner_gets_repair_requests_and_a_rejected_answer_ends_the_episode(tmp_path):
    seen = []

    def bad_repair(req):
        seen.append(req)
        return json.dumps({"actions": [{"step": 2, "robot": "guider", "skill": "grasp", "target": "handled_cup",
                                        "params": {}}]})
    eps = [Episode("home", 0, "online", "parallel")]
    recs = _run(tmp_path, eps, 1, controller=ControllerConfig(fault_gripper_never_closes=True),
                planner=FunctionPlanner(_scripted_then(bad_repair), label="mine"))
    (r,) = recs.values()
    assert len(seen) == 1 and seen[0].attempt == 1 and "Repair request" in seen[0].prompt
    assert seen[0].schema["properties"]["actions"]["minItems"] == 0
    assert "object_pose" not in seen[0].feedback and "object_observed" in seen[0].feedback   # observed, not true
    (rep,) = r["repairs"]
    assert rep["source"] == "mine" and not rep["accepted"]
    assert "capability.skill" in {e["rule"] for e in rep["errors"]}
    assert not r["success"] and r["first_failed_gate"] == "grasp.bilateral_contact"


def test_fake_server_with_a_correct_repair_recovers_the_episode(tmp_path):
    """The built-in LLM path over HTTP: the server answers the plan, then a correct repair. At 8x the
    paper's bounds, home seed 1's first grasp misses (no bilateral contact); the repair's re-aligned
    grasp holds. The same episode with K = 0 fails there."""
    plan = json.loads(_core.scripted_plan_json("home", "parallel"))
    repair = {"actions": plan["actions"][2:]}
    eps = [Episode("home", 1, "online", "parallel")]
    base = _run(tmp_path, [Episode("home", 1, "scripted", "parallel")], 0, 8.0, "k0")
    assert base["home-s01-scripted-parallel"]["first_failed_gate"] == "grasp.bilateral_contact"
    with FakeLLMServer([{"content": json.dumps(plan)}, {"content": json.dumps(repair)}]) as srv:
        recs = _run(tmp_path, eps, 1, 8.0, "k1",
                    llm_config={"api": "openai", "endpoint": srv.url("openai"), "model": "fake", "max_attempts": 1})
        assert len(srv.requests) == 2 and "Repair request" in json.dumps(srv.requests[1])
    (r,) = recs.values()
    (rep,) = r["repairs"]
    assert rep["accepted"] and rep["decision"] == "repair" and rep["source"] == "online"
    assert rep["llm"]["model"] == "fake" and rep["llm"]["client"] == "openai" and rep["llm"]["latency_s"] >= 0
    assert rep["trigger"]["failed"][0]["gates"][0]["gate"] == "grasp.bilateral_contact"
    assert r["success"] and r["first_failed_gate"] is None and r["makespan_s"] > 0


def test_scripted_planner_as_a_custom_planner_answers_repairs_with_the_reference_policy(tmp_path):
    """ScriptedPlanner through the custom-planner path gets the repair requests too, and answers
    them as the scripted episodes' reference policy does."""
    from guidefetch.planners import ScriptedPlanner

    ctl = ControllerConfig(fault_gripper_never_closes=True)
    ref = FunctionPlanner(ScriptedPlanner(), label="reference")
    online = _run(tmp_path, [Episode("home", 0, "online", "parallel")], 1, controller=ctl, planner=ref, name="custom")
    scripted = _run(tmp_path, [Episode("home", 0, "scripted", "parallel")], 1, controller=ctl, name="ref")
    (a,), (b,) = online.values(), scripted.values()
    assert [x["answer"] for x in a["repairs"]] == [x["answer"] for x in b["repairs"]]
    assert a["repairs"][0]["accepted"] and a["repairs"][0]["decision"] == "repair"


def test_registered_realignment_keeps_the_first_alignment(tmp_path):
    """repair_align="registered" (the ablation): the repair's grasp aims at the registered pose
    again, so no second look is taken, and the run's configuration says so."""
    eps = [Episode("home", 0, "scripted", "parallel")]
    ctl = ControllerConfig(fault_gripper_never_closes=True)
    run_groups([RunGroup(eps, tmp_path / "reg", 1.0, 1, "registered")], progress=False, controller=ctl)
    (r,) = RecordStore(tmp_path / "reg").read()
    assert r["config"]["observation"]["realign"] == "registered"
    (rep,) = r["repairs"]
    assert rep["accepted"] and rep["realigned_to"] is None
    with pytest.raises(ConfigError, match="repair_align"):
        run_groups([RunGroup(eps, tmp_path / "bad", 1.0, 1, "nowhere")], progress=False)
