"""Acceptance 2: in C MuJoCo, with no scripted attachment, the fetcher at its pickup stop reaches the
handle, both pads touch the cup, it lifts >= 50 mm and holds 1 s with tilt <= 17 deg -- in every
scene, over several perturbation seeds. Negative controls show the measurement can fail."""
import numpy as np
import pytest

from guidefetch.sim import constants as C
from guidefetch.sim.grasp import GraspConfig, ik_dls_step, run_grasp_trial, trial_passes
from guidefetch.sim.perturb import perturbation
from guidefetch.sim.registry import SCENES

LIFT_TEST_MIN_M = 0.050     # the acceptance bar (the executor gate is 30 mm)
TILT_MAX_DEG = 17.0
SEEDS = (0, 1, 2)


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("seed", SEEDS)
def test_grasp_lift_hold(scene, seed):
    m = run_grasp_trial(scene, perturbation(scene, seed))
    assert m["ik_pos_err_m"] < 1e-3
    assert m["bilateral_contact_at_close"], m
    assert m["peak_rise_m"] >= LIFT_TEST_MIN_M, m
    assert m["retained_rise_m"] >= LIFT_TEST_MIN_M, m          # held 1 s without dropping
    assert m["contact_fraction"] == 1.0 and m["final_contact"], m
    assert m["max_tilt_deg"] <= TILT_MAX_DEG, m
    ok, failed = trial_passes(m)
    assert ok, failed


@pytest.mark.slow
def test_grasp_fails_when_the_gripper_never_closes():
    m = run_grasp_trial("home", perturbation("home", 0), GraspConfig(close_overshoot_m=-C.GRIPPER_OPEN_M))
    assert not m["bilateral_contact_at_close"]
    assert m["peak_rise_m"] < 0.005
    ok, failed = trial_passes(m)
    assert not ok and "grasp.bilateral_contact" in failed


@pytest.mark.slow
def test_grasp_fails_for_a_1000x_heavier_object():
    rec = perturbation("home", 0)
    rec["object_mass_kg"] *= 1000.0       # 5 kg: 2 x 2 N pinch at mu ~1 cannot carry 49 N
    m = run_grasp_trial("home", rec)
    assert m["peak_rise_m"] < 0.030
    ok, failed = trial_passes(m)
    assert not ok and "lift.peak_rise" in failed


def test_ik_dls_step_matches_the_normal_equations():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 6, 8))
    e = rng.normal(size=(3, 6))
    dq = ik_dls_step(J, e, 0.1)
    for w in range(3):
        ref = J[w].T @ np.linalg.solve(J[w] @ J[w].T + 0.01 * np.eye(6), e[w])
        assert dq[w] == pytest.approx(ref)
    with pytest.raises(ValueError):
        ik_dls_step(J[0], e, 0.1)
