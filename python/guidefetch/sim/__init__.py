"""Simulation: MJCF robots and scenes, backends (C MuJoCo CPU, mujoco-warp GPU), controllers, batch runner.

Asset modules: ``constants`` (every physical constant), ``registry`` (scene geometry from the
registry JSON), ``scene_files`` (scene files -> registry JSON, docs/SCENES.md), ``scene_design``
(pickup placement rules; the built-in registries from their files), ``routes`` (lengths, clearance),
``robots``/``objects``/``model`` (MJCF), ``world`` (per-episode setup), ``perturb`` (seeded
perturbations), ``grasp`` (arm controller and the C MuJoCo grasp trial), ``render`` (pictures).
"""
import os as _os

# MuJoCo picks its OpenGL backend when it is first imported; offscreen EGL works headless here.
_os.environ.setdefault("MUJOCO_GL", "egl")
