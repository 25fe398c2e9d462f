"""Offscreen pictures of the scenes: a top-down orthographic MuJoCo render with the registered
routes drawn into the scene (capsules with arrow heads), composed with a legend in matplotlib.

Needs an OpenGL backend for ``mujoco.Renderer``: ``MUJOCO_GL=egl`` (default here; Debian:
``apt-get install -y libegl1 libgl1`` plus ``libegl-mesa0`` for software EGL) or ``osmesa``
(``apt-get install -y libosmesa6``). See docs/SIM.md.
"""
from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from guidefetch.scenes.registry import scene_geometry  # noqa: E402
from guidefetch.sim.model import constants  # noqa: E402
from guidefetch.sim.model.mjcf import build_mission_model  # noqa: E402
from guidefetch.sim.model.world import reset_mission_data  # noqa: E402
from guidefetch.vocab import ROBOTS, Mode  # noqa: E402

ROUTE_RGBA = {
    "guider.start_final": (0.10, 0.35, 0.95, 1.0),
    "fetcher.start_final": (0.55, 0.35, 0.80, 1.0),
    "fetcher.final_pickup": (0.80, 0.55, 0.95, 1.0),
    "fetcher.start_pickup": (0.45, 0.05, 0.55, 1.0),
    "fetcher.pickup_final": (0.75, 0.10, 0.60, 1.0),
}
# lateral offsets so a route and its reverse stay distinguishable
ROUTE_OFFSET_M = {"guider.start_final": 0.0, "fetcher.start_final": -0.12, "fetcher.final_pickup": 0.12,
                  "fetcher.start_pickup": -0.06, "fetcher.pickup_final": 0.06}
ROUTE_Z_M = 2.7   # above the 2.4 m walls


def _add(scn, gtype, a, b, width, rgba):
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, gtype, np.zeros(3), np.zeros(3), np.zeros(9), np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, gtype, width, np.asarray(a, float), np.asarray(b, float))
    scn.ngeom += 1


def _add_sphere(scn, p, r, rgba):
    if scn.ngeom >= scn.maxgeom:
        return
    mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([r, 0, 0]),
                        np.asarray(p, float), np.eye(3).reshape(9), np.asarray(rgba, np.float32))
    scn.ngeom += 1


def _offset_polyline(wp, d):
    wp = np.asarray(wp, float)
    out = []
    for i in range(len(wp)):
        a, b = wp[max(i - 1, 0)], wp[min(i + 1, len(wp) - 1)]
        t = b - a
        n = np.array([-t[1], t[0]]) / (np.linalg.norm(t) + 1e-12)
        out.append(wp[i] + d * n)
    return np.array(out)


def render_top_down(scene: str, width_px: int = 1600) -> np.ndarray:
    """RGB image (H, W, 3) of the scene from above with both robots at their starts and every route."""
    geom = scene_geometry(scene)
    model = build_mission_model(scene, "parallel")
    data = mujoco.MjData(model)
    reset_mission_data(model, data, scene, "parallel")
    bx, by = geom["bounds"]["x"], geom["bounds"]["y"]
    margin = 0.6
    wx, wy = bx[1] - bx[0] + 2 * margin, by[1] - by[0] + 2 * margin
    height_px = int(round(width_px * wy / wx))
    cam = model.camera("top").id
    model.cam_fovy[cam] = wy           # orthographic: fovy is the visible height in metres
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width_px)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height_px)
    with mujoco.Renderer(model, height_px, width_px, max_geom=4000) as r:
        opt = mujoco.MjvOption()
        opt.sitegroup[:] = 1
        r.update_scene(data, camera="top", scene_option=opt)
        scn = r.scene
        for name in constants.ROUTE_NAMES:
            wp = _offset_polyline(geom["routes"][name]["waypoints"], ROUTE_OFFSET_M[name])
            rgba = ROUTE_RGBA[name]
            w = 0.06 if name.startswith("guider") else 0.05
            for a, b in zip(wp[:-1], wp[1:]):
                _add(scn, mujoco.mjtGeom.mjGEOM_CAPSULE, [*a, ROUTE_Z_M], [*b, ROUTE_Z_M], w, rgba)
                L = np.linalg.norm(b - a)
                if L > 0.6:   # arrow head at the segment middle, pointing along the route
                    m = (a + b) / 2
                    t = (b - a) / L
                    _add(scn, mujoco.mjtGeom.mjGEOM_ARROW, [*(m - 0.25 * t), ROUTE_Z_M + 0.05],
                         [*(m + 0.25 * t), ROUTE_Z_M + 0.05], 0.12, rgba)
            for p in wp:
                _add_sphere(scn, [*p, ROUTE_Z_M + 0.02], 0.07, rgba)
        stop = geom["pickup"]["fetcher_stop"]
        _add_sphere(scn, [stop["x"], stop["y"], ROUTE_Z_M + 0.1], 0.14, (1.0, 0.6, 0.0, 1.0))
        for p in geom["final"]["stops"].values():
            _add_sphere(scn, [p["x"], p["y"], ROUTE_Z_M + 0.1], 0.12, (0.0, 0.7, 0.2, 1.0))
        return r.render().copy()


def save_scene_png(scene: str, out_path: str, width_px: int = 1600) -> str:
    """Top-down render plus title/legend (route lengths, schedule totals vs the paper) as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    geom = scene_geometry(scene)
    img = render_top_down(scene, width_px)
    h, w = img.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100 + 1.6), dpi=100)
    ax = fig.add_axes((0, 0, 1, h / (h + 160)))
    ax.imshow(img)
    ax.axis("off")
    handles = [Line2D([0], [0], color=ROUTE_RGBA[n][:3], lw=5,
                      label=f"{n}  {geom['routes'][n]['length_m']:.2f} m") for n in constants.ROUTE_NAMES]
    handles += [Line2D([0], [0], marker="o", color="w", markerfacecolor=(1, 0.6, 0), markersize=12,
                       label="fetcher stop at pickup"),
                Line2D([0], [0], marker="o", color="w", markerfacecolor=(0, 0.7, 0.2), markersize=12,
                       label="final-station stops")]
    t = geom["totals_m"]
    p = geom.get("paper_totals_m")     # the paper scenes only
    ref = {k: f" (paper {p[k]:.2f})" if p else "" for k in ("sequential", "parallel")}
    fig.suptitle(f"{scene}: sequential {t['sequential']:.2f} m{ref['sequential']}, "
                 f"parallel {t['parallel']:.2f} m{ref['parallel']}", y=0.995, fontsize=14)
    fig.legend(handles=handles, loc="upper center", ncol=4, fontsize=10, bbox_to_anchor=(0.5, 0.975),
               frameon=False)
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


def render_grasp_frames(scene: str, out_path: str, schedule: str = "parallel", seed: int = 0,
                        scale: float = 1.0, n_frames: int = 4) -> str:
    """Close views of one mission's grasp (the ends of APPROACH, CLOSE, LIFT and HOLD) from the whole episode
    that ``diagnostics/grasp_trial.py`` runs (CPU backend and the Rust executor)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from guidefetch.diagnostics.grasp_trial import run_grasp_trial
    from guidefetch.sim.model.perturb import perturbation
    from guidefetch.sim.model.world import apply_perturbation_to_model

    rec = perturbation(scene, seed, scale)
    frames: list = []
    res = run_grasp_trial(scene, schedule, rec, frames=frames)
    model = build_mission_model(scene, schedule)
    apply_perturbation_to_model(model, rec)
    data = mujoco.MjData(model)
    base = res["aligned_base_pose"]
    k = model.body("fetcher_root").mocapid[0]
    pick = []
    for want in (Mode.APPROACH, Mode.CLOSE, Mode.LIFT, Mode.HOLD):   # the last frame of each phase that occurred
        got = [f for f in frames if f[1] == want]
        if got:
            pick.append(got[-1])
    pick = pick[:n_frames] or frames[-1:]
    stop_yaw = 2 * math.atan2(base[6], base[3])
    fig, axes = plt.subplots(1, len(pick), figsize=(4 * len(pick), 4.4), squeeze=False)
    with mujoco.Renderer(model, 480, 480) as r:
        for ax, (tt, mode, q) in zip(axes[0], pick):
            data.qpos[:] = q
            data.mocap_pos[k], data.mocap_quat[k] = base[:3], base[3:]
            mujoco.mj_forward(model, data)
            cam = mujoco.MjvCamera()
            cam.lookat[:] = data.site("object_grasp_ref").xpos
            cam.distance, cam.elevation = 0.40, -40        # from above and beside: the jaws on the bar
            cam.azimuth = np.degrees(stop_yaw) + 60
            r.update_scene(data, camera=cam)
            ax.imshow(r.render())
            ax.set_title(f"t={tt:.2f} s  {Mode(mode).name}")
            ax.axis("off")
    lift = res.get("lift") or {}
    verdict = "success" if res["success"] else f"failed {res['first_failed_gate']}"
    fig.suptitle(f"{scene} {schedule} seed {seed} (scale {scale:g}): {verdict}; peak rise "
                 f"{1000 * lift.get('peak_rise_m', float('nan')):.1f} mm, max tilt "
                 f"{lift.get('max_tilt_deg', float('nan')):.2f} deg")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


def offscreen_renderer_problem() -> str | None:
    """None when an offscreen MuJoCo renderer can be made here, else why not."""
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco/>")
        with mujoco.Renderer(m, height=8, width=8):
            pass
    except Exception as e:
        return f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {type(e).__name__}: {e}"
    return None


# --------------------------------------------------------------------------- replays of records
def replay(rec: dict):
    """Re-execute a run record's episode on the CPU backend (its plan, perturbation,
    configuration and stepping mode; ``runner.build_batch``, ``stepping.Stepper``), one control
    tick at a time. Yields ``(backend, executor, commands, simulated)`` after every tick
    (``simulated``: the physics stepped it, not computed); the caller may stop early and read the
    episode's result from ``executor.results()``."""
    import json

    from guidefetch import _core
    from guidefetch.plans import PlanOutcome
    from guidefetch.runner.batch import build_batch
    from guidefetch.runner.store import Episode
    from guidefetch.sim.backends.cpu import CpuBackend
    from guidefetch.sim.backends.stepping import SAME_RECORDS, Stepper

    if (rec.get("config") or {}).get("replan"):
        raise ValueError(f"{rec.get('episode_id')}: a run with repairs (config.replan) is not re-run here: "
                         "the repairs' answers are not replayed")
    from guidefetch.sim.control.controllers import ControllerConfig

    cfg = rec["config"]
    ctrl = ControllerConfig(**{k: v for k, v in cfg["controller"].items()
                               if k in ControllerConfig.__dataclass_fields__})
    e = Episode(rec["scene"], rec["seed"], rec["provenance"], rec["schedule"])
    p = rec["plan"]
    plan = PlanOutcome(True, p["raw"], p["normalized"], [], p["levels"],
                       compiled=_core.compile_plan(json.dumps(p["normalized"]), rec["schedule"]))
    be, ex = build_batch([e], {e.key: plan}, [rec["perturbation"]], ctrl, cfg["gates"], "cpu", {"nthread": 1})
    assert isinstance(be, CpuBackend)   # pictures read the CPU backend's state and models
    # a jump-stepped record replays under the mode with the same records (event), which yields
    # every tick where jump yields only at events
    mode = cfg.get("stepping", "full")
    stepper = Stepper(be, ex, SAME_RECORDS.get(mode, mode))
    commands = ex.commands()
    while not ex.done():
        _, commands, phys = stepper.tick(commands)
        yield be, ex, commands, bool(phys[0])


def frame_data(be, d, simulated: bool) -> None:
    """World 0 of ``be`` into ``d`` for rendering: its physics state and root poses, and for a
    computed (event-stepped) tick the cup at the row's pose and the legs at their gait targets."""
    from guidefetch.sim.backends.cpu import SPEC_STATE

    m = be.models[0]
    mujoco.mj_setState(m, d, be.state[0], SPEC_STATE)
    d.mocap_pos[:], d.mocap_quat[:] = be.mocap_pose(0)
    if not simulated:
        F, row, a = be.fields, be.last_snapshot[0, -1], be.ix.obj_qadr
        d.qpos[a:a + 3] = row[F["object_x"]:F["object_z"] + 1]
        d.qpos[a + 3:a + 7] = row[F["object_qw"]:F["object_qz"] + 1]
        for r in ROBOTS:
            d.qpos[be.ix.leg_qadr[r]] = be.ctrl[0, be.ix.leg_act[r]]
    mujoco.mj_forward(m, d)


# The grasp camera: from the fetcher's side of the support, above the jaw and the cup, so that the
# jaw, the cup and the support's edge between them and the robot are in frame (the support does not
# hide the cup from there, and the arm does not hide the jaw).
GRASP_CAMERA_DISTANCE_M = 0.6
GRASP_CAMERA_ELEVATION_DEG = -35.0
GRASP_CAMERA_SIDE_DEG = 70.0       # off the line from the cup to the fetcher, toward its left


def grasp_camera(m, d) -> mujoco.MjvCamera:
    """A free camera aimed at the midpoint of the cup and the gripper's grasp point
    (``fetcher_tcp``), from the fetcher's side, above (the constants above)."""
    cup = d.xpos[m.body("handled_cup").id].copy()
    tcp = d.site("fetcher_tcp").xpos.copy()
    root = d.xpos[m.body("fetcher_root").id]
    toward_robot = root[:2] - cup[:2]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = 0.5 * (cup + tcp)
    cam.distance, cam.elevation = GRASP_CAMERA_DISTANCE_M, GRASP_CAMERA_ELEVATION_DEG
    # MuJoCo's azimuth points from the camera toward lookat: the camera sits on the robot's side
    cam.azimuth = float(np.degrees(np.arctan2(-toward_robot[1], -toward_robot[0]))) + GRASP_CAMERA_SIDE_DEG
    return cam


def hold_end_still(rec: dict, width: int = 640, height: int = 480) -> tuple[np.ndarray, dict]:
    """A still of the record's episode at the end of its hold (the last HOLD tick, or the tick
    its world ended in during the hold), from :func:`grasp_camera`: the jaw, the cup and the
    support's edge in frame. Returns ``(rgb (height, width, 3), {"time_s", "fetcher_mode"})``."""
    from guidefetch.vocab import Mode

    d = None
    last = None
    for be, _, commands, simulated in replay(rec):
        mode = int(commands["mode"][0, 1])
        if d is None:
            d = mujoco.MjData(be.models[0])
        if mode == Mode.HOLD or (last is not None and last[1] == Mode.HOLD):
            frame_data(be, d, simulated)
            last = (be.time_s, mode)
            if mode != Mode.HOLD:          # the tick the hold ended in (passed or failed)
                break
        elif last is not None:
            break
    if d is None or last is None:
        raise ValueError(f"{rec['episode_id']}: the re-run never reached HOLD")
    m = be.models[0]
    cam = grasp_camera(m, d)
    with mujoco.Renderer(m, height=height, width=width) as r:
        r.update_scene(d, cam)
        img = r.render().copy()
    return img, {"time_s": float(last[0]), "fetcher_mode": last[1]}
