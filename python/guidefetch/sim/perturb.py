"""Seeded episode perturbations (paper section 5.2), one record per (scene, seed).

The record is generated once from a recorded generator seed and copied unchanged into all four
conditions (scripted/online x sequential/parallel). The generator seed is a stable hash
(SHA-256) of ``"guidefetch-perturb/v1/{scene}/{seed}"`` -- never Python's ``hash()``, which is
salted per process.

Bounds (constants.py): robot start offsets <= 10 mm (uniform in a disc), object translation
<= 1.5 mm, object yaw <= 0.5 deg, object mass uniform in [5.00, 5.25] g, and one sliding-friction
coefficient for the object's contacts (pads and support) uniform in ``PERTURB_FRICTION_RANGE``.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

from guidefetch.sim import constants as C

SCHEMA = "guidefetch-perturb/v1"


def generator_seed(scene: str, seed: int) -> int:
    digest = hashlib.sha256(f"{SCHEMA}/{scene}/{int(seed)}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _disc(rng: np.random.Generator, radius: float) -> list[float]:
    r = radius * math.sqrt(rng.uniform())
    a = rng.uniform(0.0, 2 * math.pi)
    return [r * math.cos(a), r * math.sin(a)]


def perturbation(scene: str, seed: int) -> dict:
    """The JSON-serializable perturbation record of (scene, seed)."""
    gseed = generator_seed(scene, seed)
    rng = np.random.Generator(np.random.PCG64(gseed))
    rec = {
        "schema": SCHEMA,
        "scene": scene,
        "seed": int(seed),
        "generator_seed": gseed,
        "guider_start_offset_m": _disc(rng, C.PERTURB_START_MAX_M),
        "fetcher_start_offset_m": _disc(rng, C.PERTURB_START_MAX_M),
        "object_offset_m": _disc(rng, C.PERTURB_OBJECT_XY_MAX_M),
        "object_yaw_offset_deg": float(rng.uniform(-C.PERTURB_OBJECT_YAW_MAX_DEG, C.PERTURB_OBJECT_YAW_MAX_DEG)),
        "object_mass_kg": float(rng.uniform(*C.OBJECT_MASS_RANGE_KG)),
        "friction": float(rng.uniform(*C.PERTURB_FRICTION_RANGE)),
    }
    return rec


def check_perturbation(rec: dict) -> list[dict]:
    """Bound violations of a record (empty when it is inside every bound)."""
    bad = []

    def need(ok, rule, msg):
        if not ok:
            bad.append({"rule": f"perturb.{rule}", "message": msg})

    for k in ("guider_start_offset_m", "fetcher_start_offset_m"):
        n = math.hypot(*rec[k])
        need(n <= C.PERTURB_START_MAX_M + 1e-12, k, f"{k}: |offset| {n:.4g} m > {C.PERTURB_START_MAX_M} m")
    n = math.hypot(*rec["object_offset_m"])
    need(n <= C.PERTURB_OBJECT_XY_MAX_M + 1e-12, "object_offset_m", f"|object offset| {n:.4g} m > 1.5 mm")
    y = abs(rec["object_yaw_offset_deg"])
    need(y <= C.PERTURB_OBJECT_YAW_MAX_DEG, "object_yaw", f"|yaw| {y:.4g} deg > 0.5 deg")
    m = rec["object_mass_kg"]
    need(C.OBJECT_MASS_RANGE_KG[0] <= m <= C.OBJECT_MASS_RANGE_KG[1], "object_mass", f"mass {m} kg outside 5.00-5.25 g")
    f = rec["friction"]
    need(C.PERTURB_FRICTION_RANGE[0] <= f <= C.PERTURB_FRICTION_RANGE[1], "friction", f"friction {f} outside range")
    return bad
