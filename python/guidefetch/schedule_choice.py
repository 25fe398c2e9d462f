"""``--schedules auto``: the schedule chosen by the planner, and the scripted reference's choice.

An experiment may request the schedule ``auto`` (:data:`guidefetch.vocab.AUTO`) instead of
``sequential`` or ``parallel``. Its prompt states the goal and describes both admissible plan
structures without naming either (:mod:`guidefetch.llm.prompts`), its JSON schema admits both
(:func:`guidefetch.llm.schema.plan_json_schema`), and the planner chooses.

**The choice is read from the plan** (:func:`choose`): the answer is validated against both
schedules by the same validator as every plan (``_core.validate_plan``). Accepted under exactly one
schedule, that one is chosen, and the episode is simulated with it. Rejected under both, the
episode is plan-invalid; its record keeps the violations of the schedule with fewer violations
(ties: the first of ``SCHEDULES``, sequential) and names that schedule as ``chosen``, which then
means only "the structure the rejected answer came closest to".

**The scripted reference chooses by the estimated makespan** (:func:`estimated_makespans`,
:func:`reference_schedule`), from the registered route lengths ``L`` (the polylines of the
scene registry, ``_core.registry_json``), the controller's robot speeds ``v_g``, ``v_f``
(``ControllerConfig.guider_speed_mps``, ``fetcher_speed_mps``) and the manipulation window
``W = stage_s + approach_s + close_timeout_s + lift_s + hold_s`` of the gate configuration::

    T_par = max(L[guider.start_final] / v_g,
                L[fetcher.start_pickup] / v_f + W + L[fetcher.pickup_final] / v_f)
    T_seq = (L[fetcher.start_final] + L[fetcher.final_pickup]) / v_f + W + L[fetcher.pickup_final] / v_f

The reference is the schedule of smaller estimate (a tie goes to sequential, one robot). It is an
estimate for the choice only, not a prediction of the simulated makespan: turns, the arrival
radius and the close phase's early end at first contact (``close_timeout_s`` is its bound) are
left out, and nothing in it is fitted to simulated runs.

A record of an ``auto`` episode has ``schedule`` = the chosen schedule and ``schedule_choice`` =
``{"requested": "auto", "chosen", "reference", "estimated_makespan_s": {"sequential", "parallel"}}``;
its episode id ends in ``-auto`` (``home-s00-scripted-auto``). Online and custom-planner episodes
carry the same ``reference`` (the scripted choice under the run's controller and gates), so the
analysis can count agreement (Table 1's "Schedule-choice agreement" row).
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from guidefetch.vocab import AUTO, SCHEDULES

#: The robot speeds (m/s) of the default controller (``ControllerConfig``), used where no controller
#: is given. This module is in the planning layer, below ``sim.control`` (docs/ARCHITECTURE.md,
#: "Layers"), so it cannot read them there; ``tests/test_schedule_auto.py`` checks they are equal.
DEFAULT_SPEEDS_MPS = {"guider": 0.22, "fetcher": 0.22}

__all__ = ["AUTO", "WINDOW_KEYS", "complete_choice", "estimated_makespans", "manipulation_window_s",
           "reference_schedule", "scripted_auto_plan"]

#: the gate-configuration durations (s) that make up the manipulation window of the estimate
WINDOW_KEYS = ("stage_s", "approach_s", "close_timeout_s", "lift_s", "hold_s")


def manipulation_window_s(gates: Mapping[str, Any] | None = None) -> float:
    """``stage_s + approach_s + close_timeout_s + lift_s + hold_s`` of ``gates`` (a full gate
    configuration or overrides of the default, ``_core.gate_config_json``)."""
    from guidefetch import _core

    g = json.loads(_core.gate_config_json()) | dict(gates or {})
    return float(sum(float(g[k]) for k in WINDOW_KEYS))


def route_lengths_m(scene: str) -> dict[str, float]:
    """Each registered route's polyline length (m) of ``scene``."""
    from guidefetch.scenes.registry import polyline_length_m, route_waypoints, scene_geometry
    from guidefetch.vocab import ROUTES

    geom = scene_geometry(scene)
    return {r: polyline_length_m(route_waypoints(geom, r)) for r in ROUTES}


def estimated_makespans(scene: str, controller: Any = None,
                        gates: Mapping[str, Any] | None = None) -> dict[str, float]:
    """``{"sequential": T_seq, "parallel": T_par}`` in seconds (the module's formula), with the
    speeds of ``controller`` (a ``ControllerConfig``; None: :data:`DEFAULT_SPEEDS_MPS`)."""
    if controller is None:
        vg, vf = DEFAULT_SPEEDS_MPS["guider"], DEFAULT_SPEEDS_MPS["fetcher"]
    else:
        vg, vf = float(controller.guider_speed_mps), float(controller.fetcher_speed_mps)
    L = route_lengths_m(scene)
    w = manipulation_window_s(gates)
    deliver = L["fetcher.pickup_final"] / vf
    par = max(L["guider.start_final"] / vg, L["fetcher.start_pickup"] / vf + w + deliver)
    seq = (L["fetcher.start_final"] + L["fetcher.final_pickup"]) / vf + w + deliver
    return {"sequential": float(seq), "parallel": float(par)}


def reference_schedule(estimates: Mapping[str, float]) -> str:
    """The schedule of smaller estimated makespan (a tie: the first of ``SCHEDULES``)."""
    return min(SCHEDULES, key=lambda s: (float(estimates[s]), SCHEDULES.index(s)))


def choice_of(chosen: str) -> dict:
    """The part of a record's ``schedule_choice`` the plan itself gives."""
    return {"requested": AUTO, "chosen": chosen}


def complete_choice(plan: Any, scene: str, controller: Any = None,
                    gates: Mapping[str, Any] | None = None) -> Any:
    """``plan`` (a ``PlanOutcome``) with its ``schedule_choice`` completed by the scripted reference's choice and the
    estimates under ``controller`` and ``gates`` (the run's); a plan of a fixed schedule is left
    as is. Returns ``plan`` (changed in place)."""
    if plan.schedule_choice is None:
        return plan
    est = estimated_makespans(scene, controller, gates)
    plan.schedule_choice = {"requested": AUTO, "chosen": plan.schedule_choice["chosen"],
                            "reference": reference_schedule(est), "estimated_makespan_s": est}
    return plan


def scripted_auto_plan(scene: str, controller: Any = None,
                       gates: Mapping[str, Any] | None = None) -> tuple[str, dict[str, float]]:
    """The scripted reference's answer to an ``auto`` request: the scripted plan text of the
    schedule of smaller estimated makespan, and the estimates."""
    from guidefetch import _core

    est = estimated_makespans(scene, controller, gates)
    return _core.scripted_plan_json(scene, reference_schedule(est)), est
