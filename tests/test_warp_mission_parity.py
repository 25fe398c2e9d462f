"""Whole missions on the warp backend against the CPU backend (issue 33): complete scripted
episodes through navigation, grasp, lift, hold and delivery, one batch per backend, compared by
verdict, terminal states, first failed gate, failed checks and every gate measurement.

Two variants of one comparison:
- on warp's CPU device (``slow``, in CI): home, seed 0, both schedules;
- on a CUDA GPU (``gpu``, skipped without one): one seed per scene, both schedules.

The tolerances state what the backends agree to at the default settings (``WarpSettings``):
the largest differences over the 24 episodes at the paper's bounds in the reduced sweep on warp's
CPU device, 5.0 mm (peak rise) and 2.16 deg (tilt), rounded up
(``docs/results/warp_cpu_device_sweep_reduced.md``; BENCHMARKS.md, "Warp solver settings"). They
are wider than the 1 mm and 0.5 deg the backends were asked to meet, which they do not: the median
difference is 0.17 mm and 0.22 deg, but a warp world's lift also moves by tenths of a degree with
the batch's size alone (docs/GPU.md, "What float32 leaves"). A verdict, a gate or a check that
differs fails at once."""
from __future__ import annotations

import pytest

import prereqs

HAS_MJW = prereqs.have("warp", why="the warp backend on warp's CPU device") and \
    prereqs.have("mujoco_warp", why="the warp backend on warp's CPU device")

LENGTH_TOL_M = 6e-3          # peak/retained rise, minimum separation, grasp-reference distance
ANGLE_TOL_DEG = 2.5          # maximum tilt
CONTACT_FRACTION_TOL = 0.02  # hold contact fraction (one frame in 50)
MAKESPAN_TOL_S = 0.021       # one control tick (4 substeps of 5 ms) and float rounding
EXACT = ("success", "first_failed_gate", "failed_checks", "failed_action", "terminal", "hold_frames")


def _cuda() -> bool:
    if not HAS_MJW:
        return False
    import warp as wp

    wp.config.quiet = True
    wp.init()
    return wp.get_cuda_device_count() > 0


def mission_differences(cpu: dict, warp: dict) -> list[str]:
    """What in two records of one episode differs beyond the stated tolerances."""
    probs = [f"{k}: cpu {cpu.get(k)!r} warp {warp.get(k)!r}" for k in EXACT if cpu.get(k) != warp.get(k)]
    la, lb = cpu.get("lift") or {}, warp.get("lift") or {}
    if la.get("final_contact") != lb.get("final_contact"):
        probs.append(f"lift.final_contact: cpu {la.get('final_contact')} warp {lb.get('final_contact')}")
    for k in sorted(set(la) | set(lb)):
        if k == "final_contact":
            continue
        a, b = la.get(k), lb.get(k)
        if (a is None) != (b is None):
            probs.append(f"lift.{k}: cpu {a} warp {b}")
            continue
        if a is None:
            continue
        tol = ANGLE_TOL_DEG if k.endswith("_deg") else LENGTH_TOL_M if k.endswith("_m") else CONTACT_FRACTION_TOL
        if not abs(a - b) <= tol:
            probs.append(f"lift.{k}: cpu {a:.6g} warp {b:.6g} (|d| {abs(a - b):.3g} > {tol:g})")
    for k in ("makespan_s", "sim_time_s"):
        a, b = cpu.get(k), warp.get(k)
        if (a is None) != (b is None) or (a is not None and not abs(a - b) <= MAKESPAN_TOL_S):
            probs.append(f"{k}: cpu {a} warp {b}")
    return probs


def _compare(tmp_path, episodes, device: str) -> dict[str, dict]:
    from guidefetch.runner.batch import run_batch
    from guidefetch.runner.store import RecordStore
    from guidefetch.sim.backends.warp.settings import WarpSettings

    st = WarpSettings()
    run_batch(episodes, tmp_path / "cpu", backend="cpu", progress=False)
    run_batch(episodes, tmp_path / "warp", backend="warp", progress=False,
              backend_kw={"device": device, "settings": st})
    cpu = {r["episode_id"]: r for r in RecordStore(tmp_path / "cpu").read()}
    warp = {r["episode_id"]: r for r in RecordStore(tmp_path / "warp").read()}
    assert sorted(cpu) == sorted(warp) and len(cpu) == len(episodes)
    assert all(r["config"]["solver"] == st.to_json() for r in warp.values())    # the settings that ran
    assert all("solver" not in r["config"] for r in cpu.values())
    for r in cpu.values():       # the whole mission ran: a grasp, a lift and a hold were measured
        assert r["lift"]["peak_rise_m"] is not None and r["hold_frames"] > 0, r["episode_id"]
    problems = {e: mission_differences(cpu[e], warp[e]) for e in sorted(cpu)}
    assert not any(problems.values()), {e: p for e, p in problems.items() if p}
    return warp


def test_the_comparison_can_fail():
    base = {"success": True, "first_failed_gate": None, "failed_checks": [], "failed_action": None,
            "terminal": {"b_grasp": True}, "hold_frames": 100, "makespan_s": 60.0, "sim_time_s": 60.0,
            "lift": {"peak_rise_m": 0.09, "max_tilt_deg": 5.0, "contact_fraction": 1.0, "final_contact": True}}
    assert mission_differences(base, base) == []
    for change in ({"success": False}, {"first_failed_gate": "hold.tilt"}, {"makespan_s": 60.05},
                   {"lift": {**base["lift"], "peak_rise_m": 0.09 + 2 * LENGTH_TOL_M}},
                   {"lift": {**base["lift"], "max_tilt_deg": 5.0 + 2 * ANGLE_TOL_DEG}},
                   {"lift": {**base["lift"], "final_contact": False}},
                   {"lift": {**base["lift"], "peak_rise_m": None}}):
        assert mission_differences(base, base | change), change


@pytest.mark.slow
@pytest.mark.skipif(not HAS_MJW, reason="needs warp + mujoco_warp importable")
def test_whole_missions_on_warps_cpu_device_match_the_cpu_backend(tmp_path):
    from guidefetch.runner.store import episode_list

    _compare(tmp_path, episode_list("home", "1", "scripted", "sequential,parallel"), "cpu")


@pytest.mark.gpu
@pytest.mark.skipif(not _cuda(), reason="needs a CUDA GPU with warp + mujoco_warp")
def test_whole_missions_on_a_gpu_match_the_cpu_backend(tmp_path):
    from guidefetch.runner.store import episode_list

    _compare(tmp_path, episode_list("home,supermarket,hospital", "1", "scripted", "sequential,parallel"), "cuda:0")


@pytest.mark.slow
@pytest.mark.skipif(not HAS_MJW, reason="needs warp + mujoco_warp importable")
def test_repairs_on_warps_cpu_device_follow_the_cpu_backend(tmp_path):
    """Replanning on the warp backend (its ``realign``): a gripper that never closes fails the grasp
    gate, the scripted policy repairs once, the repaired grasp fails again; the same repairs, action
    ids and states as on the CPU backend."""
    from guidefetch.runner.batch import run_batch
    from guidefetch.runner.store import Episode, RecordStore
    from guidefetch.sim.control.controllers import ControllerConfig

    eps = [Episode("home", 0, "scripted", "parallel")]
    ctl = ControllerConfig(fault_gripper_never_closes=True)
    run_batch(eps, tmp_path / "cpu", backend="cpu", progress=False, controller=ctl, replan=1)
    run_batch(eps, tmp_path / "warp", backend="warp", progress=False, controller=ctl, replan=1,
              backend_kw={"device": "cpu"})
    (c,) = RecordStore(tmp_path / "cpu").read()
    (w,) = RecordStore(tmp_path / "warp").read()
    assert [(x["decision"], x["accepted"], x["actions"]) for x in w["repairs"]] == \
        [(x["decision"], x["accepted"], x["actions"]) for x in c["repairs"]]
    assert len(w["repairs"]) == 1 and w["repairs"][0]["accepted"]
    assert [(a["id"], a["state"]) for a in w["actions"]] == [(a["id"], a["state"]) for a in c["actions"]]
    assert w["first_failed_gate"] == c["first_failed_gate"] == "grasp.bilateral_contact"
    assert [t["mode"] for t in w["mode_transitions"]] == [t["mode"] for t in c["mode_transitions"]]
