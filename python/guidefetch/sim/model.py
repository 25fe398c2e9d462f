"""Assembly of MuJoCo models: mission worlds (scene + both robots + cup) and standing worlds.

One mission model per scene serves both schedules (one batched model for mujoco_warp): both
robots are present with mocap roots; in sequential worlds the runner parks the guider at
``PARKED_XY_M`` (far outside the scene; its geoms never collide in mission models anyway).
:func:`build_mission_model` takes the schedule only to place the guider in the model's default
mocap pose, so ``mj_resetData`` already gives the right start.

Sensors (``snapshot_sensor_layout``), in this order: object_pos (3), object_quat (4), ee_pos (3),
grasp_ref_pos (3), stator_contact (1), jaw_contact (1), separation (1),
guider_root_pos (3), fetcher_root_pos (3). ``stator_contact`` / ``jaw_contact`` are MuJoCo's contact sensor with
``data="found"``: the NUMBER of contacts between a gripper side (the stator body, the mover body)
and the cup (> 0 means touching). ``separation`` is the
signed distance between ``object_base`` (through its mesh twin ``object_base_probe``) and
``pickup_support`` (cut off at ``SEPARATION_CUTOFF_M``).

Shared by both backends (``backend_cpu``, ``backend_warp``):

- :func:`name_id` and :class:`ModelIndex`: name → index lookups of a mission model (the same in
  every scene, and in the warp backend's stripped model);
- :func:`apply_world_model`: one world's perturbation (and the heavy-object fault) applied to its
  model, as both backends' physics see it;
- :func:`mission_start`: the per-world mission start (routes, start poses and offsets, parked
  guiders, root heights, standing pose, grasp alignment) both backends set up the same way.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from guidefetch.sim import constants as C
from guidefetch.sim import controllers as K
from guidefetch.sim.objects import object_assets_xml, object_xml
from guidefetch.sim.registry import scene_geometry
from guidefetch.sim.robots import fetcher_xml, guider_xml, stand_height_m
from guidefetch.vocab import ROBOTS

if TYPE_CHECKING:
    from guidefetch.sim.backend import WorldSpec
    from guidefetch.sim.grasp import GraspConfig, RegisteredAlignment

SEPARATION_CUTOFF_M = 1.0
SENSORS = (("object_pos", 3), ("object_quat", 4), ("ee_pos", 3), ("grasp_ref_pos", 3),
           ("stator_contact", 1), ("jaw_contact", 1), ("separation", 1),
           ("guider_root_pos", 3), ("fetcher_root_pos", 3))


def _f(*v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _header(name: str, extent: float) -> str:
    return f"""<mujoco model="{name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{C.TIMESTEP_S}" integrator="{C.INTEGRATOR}" cone="{C.CONE}" impratio="{C.IMPRATIO:g}"/>
  <size memory="64M"/>
  <statistic extent="{extent:.3g}" center="0 0 0.5"/>
  <visual><global offwidth="1920" offheight="1440"/><quality shadowsize="4096"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.25 0.25 0.25" specular="0 0 0"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.96 0.95 0.92" rgb2="0.90 0.89 0.86"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true"/>
    {object_assets_xml()}
  </asset>"""


def _box_geom(b: dict, contype: int = 0, conaffinity: int = 0, extra: str = "") -> str:
    return (f'<geom name="{b["name"]}" type="box" pos="{_f(*b["center"])}" size="{_f(*b["half_size"])}" '
            f'rgba="{_f(*b["rgba"])}" contype="{contype}" conaffinity="{conaffinity}" {extra}/>')


def _scene_worldbody(geom: dict) -> str:
    bx, by = geom["bounds"]["x"], geom["bounds"]["y"]
    cx, cy = (bx[0] + bx[1]) / 2, (by[0] + by[1]) / 2
    hx, hy = (bx[1] - bx[0]) / 2 + 1, (by[1] - by[0]) / 2 + 1
    fr = _f(*C.OBJECT_FRICTION)
    parts = [f'<light pos="{_f(cx, cy, 8)}" dir="0 0 -1" directional="true" diffuse="0.35 0.35 0.35" '
             'specular="0 0 0"/>',
             f'<geom name="floor" type="plane" pos="{_f(cx, cy, 0)}" size="{_f(hx, hy, 0.1)}" material="floor" '
             f'contype="{C.BIT_STATIC}" conaffinity="0" condim="3"/>']
    # background scene physics is off (paper 5.1): walls/furniture/seat are visual only
    parts += [_box_geom(o) for o in geom["obstacles"]]
    parts += [_box_geom(b) for b in geom["final"]["seat"]]
    parts.append(_box_geom(dict(geom["pickup"]["support"], rgba=[0.85, 0.45, 0.15, 1.0]), C.BIT_STATIC, 0,
                           f'condim="{C.OBJECT_CONDIM}" friction="{fr}"'))
    ext = max(bx[1] - bx[0], by[1] - by[0])
    parts.append(f'<camera name="top" mode="fixed" pos="{_f(cx, cy, 30)}" xyaxes="1 0 0 0 1 0" '
                 f'projection="orthographic" fovy="{ext * 0.75:.4g}"/>')
    return "\n    ".join(parts)


def _sensor_xml(include_guider: bool) -> str:
    s = f"""
  <sensor>
    <framepos name="object_pos" objtype="xbody" objname="handled_cup"/>
    <framequat name="object_quat" objtype="xbody" objname="handled_cup"/>
    <framepos name="ee_pos" objtype="site" objname="fetcher_ee"/>
    <framepos name="grasp_ref_pos" objtype="site" objname="object_grasp_ref"/>
    <contact name="stator_contact" body1="fetcher_gripper_stator" body2="handled_cup" data="found"/>
    <contact name="jaw_contact" body1="fetcher_gripper_mover" body2="handled_cup" data="found"/>
    <distance name="separation" geom1="object_base_probe" geom2="pickup_support" cutoff="{SEPARATION_CUTOFF_M}"/>"""
    if include_guider:
        s += '\n    <framepos name="guider_root_pos" objtype="xbody" objname="guider_root"/>'
    s += '\n    <framepos name="fetcher_root_pos" objtype="xbody" objname="fetcher_root"/>\n  </sensor>'
    return s


def mission_xml(scene: str, schedule: str = "parallel") -> str:
    """MJCF text of the mission world of ``scene`` (see module docstring)."""
    if schedule not in C.SCHEDULE_ROUTES:
        raise ValueError(f"schedule: expected one of {list(C.SCHEDULE_ROUTES)}, found {schedule!r}")
    geom = scene_geometry(scene)
    st = geom["starts"]
    gpose = (st["guider"]["x"], st["guider"]["y"], st["guider"]["yaw"])
    if schedule == "sequential":
        gpose = (*C.PARKED_XY_M, 0.0)
    fpose = (st["fetcher"]["x"], st["fetcher"]["y"], st["fetcher"]["yaw"])
    g, f = guider_xml("mocap", gpose), fetcher_xml("mocap", fpose)
    op = geom["pickup"]["object_pose"]
    ext = max(np.ptp(geom["bounds"]["x"]), np.ptp(geom["bounds"]["y"]))
    return f"""{_header(f"guidefetch_{scene}", ext)}
  <default>{g["default"]}{f["default"]}
  </default>
  <worldbody>
    {_scene_worldbody(geom)}
    {g["body"]}
    {f["body"]}
    {object_xml((op["x"], op["y"], op["z"]), op["yaw"])}
  </worldbody>
  <actuator>{g["actuator"]}{f["actuator"]}
  </actuator>{_sensor_xml(True)}
</mujoco>"""


@functools.cache
def _compiled(scene: str, schedule: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(mission_xml(scene, schedule))


def build_mission_model(scene: str, schedule: str = "parallel") -> mujoco.MjModel:
    """Compiled mission model (a fresh copy; callers may edit masses/friction per world)."""
    return _copy(_compiled(scene, schedule))


def _copy(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy
    return copy.deepcopy(m)


def standing_xml(robot: str) -> str:
    """A floor and one robot with a free root, feet/legs colliding (standing test)."""
    frag = guider_xml("free") if robot == "guider" else fetcher_xml("free")
    return f"""{_header(f"guidefetch_stand_{robot}", 3)}
  <default>{frag["default"]}
  </default>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="5 5 0.1" material="floor" contype="{C.BIT_STATIC}" conaffinity="0"
          friction="1 0.02 0.001"/>
    {frag["body"]}
  </worldbody>
  <actuator>{frag["actuator"]}
  </actuator>
</mujoco>"""


def build_standing_model(robot: str) -> mujoco.MjModel:
    if robot not in ("guider", "fetcher"):
        raise ValueError(f"robot: expected 'guider' or 'fetcher', found {robot!r}")
    return mujoco.MjModel.from_xml_string(standing_xml(robot))


def snapshot_sensor_layout(model: mujoco.MjModel) -> dict[str, tuple[int, int]]:
    """``{sensor name: (adr, dim)}`` into ``data.sensordata`` for the named snapshot sensors."""
    out = {}
    for name, dim in SENSORS:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if i < 0:
            continue
        if int(model.sensor_dim[i]) != dim:
            raise ValueError(f"sensor {name}: expected dim {dim}, found {int(model.sensor_dim[i])}")
        out[name] = (int(model.sensor_adr[i]), dim)
    return out


def root_height_m(robot: str) -> float:
    """Height of the mocap root in mission worlds (the nominal standing height)."""
    return stand_height_m(robot)


# --- name → index lookups (both backends) --------------------------------------------------------
def name_id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """Index of the ``kind`` element named ``name`` in ``m``; KeyError naming it if there is none."""
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise KeyError(f"model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return i


class ModelIndex:
    """Name → index lookups of one mission model (identical across scenes, and in the warp
    backend's stripped model, which has no sensors: ``sensors`` is then empty)."""

    LEGS = ("FL", "FR", "RL", "RR")
    LEG_PHASE = {"FL": math.pi, "FR": 0.0, "RL": 0.0, "RR": math.pi}   # diagonal pairs trot together

    def __init__(self, m: mujoco.MjModel):
        A, J, B, S = (mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY,
                      mujoco.mjtObj.mjOBJ_SITE)
        self.leg_act = {r: np.array([name_id(m, A, f"{r}_{leg}_{j}") for leg in self.LEGS
                                     for j in ("hip", "thigh", "calf")]) for r in ROBOTS}
        self.leg_qadr = {r: np.array([m.jnt_qposadr[name_id(m, J, f"{r}_{leg}_{j}_joint")] for leg in self.LEGS
                                      for j in ("hip", "thigh", "calf")]) for r in ROBOTS}
        self.leg_dadr = {r: np.array([m.jnt_dofadr[name_id(m, J, f"{r}_{leg}_{j}_joint")] for leg in self.LEGS
                                      for j in ("hip", "thigh", "calf")]) for r in ROBOTS}
        self.arm_act = np.array([name_id(m, A, f"fetcher_{j}") for j in C.ARM_JOINT_NAMES])
        self.arm_qadr = np.array([m.jnt_qposadr[name_id(m, J, f"fetcher_{j}")] for j in C.ARM_JOINT_NAMES])
        self.gripper_act = name_id(m, A, "fetcher_gripper")
        self.root_body = {r: name_id(m, B, f"{r}_root") for r in ROBOTS}
        self.mocap = {r: int(m.body_mocapid[self.root_body[r]]) for r in ROBOTS}
        obj_j = name_id(m, J, "handled_cup_joint")
        self.obj_qadr = int(m.jnt_qposadr[obj_j])
        self.obj_dadr = int(m.jnt_dofadr[obj_j])
        self.obj_body = name_id(m, B, "handled_cup")
        # what the snapshot's frame and contact sensors observe (the warp backend reads them directly)
        self.ee_site = name_id(m, S, "fetcher_ee")
        self.grasp_ref_site = name_id(m, S, "object_grasp_ref")
        self.gripper_body = (name_id(m, B, "fetcher_gripper_stator"), name_id(m, B, "fetcher_gripper_mover"))
        self.sensors = snapshot_sensor_layout(m)
        self.leg_phase = np.array([self.LEG_PHASE[leg] for leg in self.LEGS])


# --- per-world setup (both backends) --------------------------------------------------------------
def apply_world_model(m: mujoco.MjModel, perturbation: dict, object_mass_scale: float = 1.0) -> None:
    """One world's model fields, in place: its perturbation (world.apply_perturbation_to_model),
    then the heavy-object fault's mass and inertia scale (``ControllerConfig.fault_object_mass_scale``)
    and the constants derived from them (mj_setConst)."""
    from guidefetch.sim.world import apply_perturbation_to_model

    apply_perturbation_to_model(m, perturbation)
    if object_mass_scale != 1.0:
        b = name_id(m, mujoco.mjtObj.mjOBJ_BODY, "handled_cup")
        m.body_mass[b] *= object_mass_scale
        m.body_inertia[b] *= object_mass_scale
        mujoco.mj_setConst(m, mujoco.MjData(m))


@dataclasses.dataclass
class MissionStart:
    """Where and how every world of a batch starts its mission, as both backends set it up.
    Per-robot entries are keyed by robot name (``vocab.ROBOTS``)."""

    geoms: dict[str, dict]               # scene -> its registered geometry (registry.scene_geometry)
    routes: K.RouteTable                 # every world's routes
    parked: np.ndarray                   # (nworld,) bool: sequential worlds (the guider parked outside the scene)
    start_xy: dict[str, np.ndarray]      # (nworld, 2) route start (a parked guider: PARKED_XY_M)
    start_yaw: dict[str, np.ndarray]     # (nworld,) heading at the start (rad)
    offset_xy: dict[str, np.ndarray]     # (nworld, 2) start offset (perturbation; 0 for a parked guider)
    root_z: dict[str, float]             # mocap root height (robots.stand_height_m)
    stand_q: dict[str, np.ndarray]       # (3,) hip, thigh, calf standing targets (every leg)
    grasp_cfg: GraspConfig
    alignment: RegisteredAlignment       # the fetcher's arm keyframes, solved per world at STAGE
    jaw_open_rad: float


def mission_start(worlds: list[WorldSpec]) -> MissionStart:
    """The :class:`MissionStart` of ``worlds`` (setup only, not in the tick loop)."""
    from guidefetch.sim.grasp import GraspConfig, RegisteredAlignment
    from guidefetch.sim.robots import jaw_open_rad

    geoms = {s: scene_geometry(s) for s in sorted({w.scene for w in worlds})}
    routes = K.RouteTable([{k: v["waypoints"] for k, v in geoms[w.scene]["routes"].items()} for w in worlds])
    parked = np.array([w.schedule == "sequential" for w in worlds], dtype=bool)
    start = {r: np.array([[geoms[w.scene]["starts"][r][k] for k in ("x", "y")] for w in worlds], float)
             for r in ROBOTS}
    syaw = {r: np.array([geoms[w.scene]["starts"][r]["yaw"] for w in worlds], float) for r in ROBOTS}
    off = {r: np.array([w.perturbation[f"{r}_start_offset_m"][:2] for w in worlds], float) for r in ROBOTS}
    start["guider"][parked] = np.asarray(C.PARKED_XY_M)
    off["guider"][parked] = 0.0
    stand = {"guider": C.GUIDER_STAND_Q_RAD, "fetcher": C.FETCHER_STAND_Q_RAD}
    grasp_cfg = GraspConfig()
    return MissionStart(geoms=geoms, routes=routes, parked=parked, start_xy=start, start_yaw=syaw, offset_xy=off,
                        root_z={r: stand_height_m(r) for r in ROBOTS},
                        stand_q={r: np.array([stand[r][j] for j in ("hip", "thigh", "calf")]) for r in ROBOTS},
                        grasp_cfg=grasp_cfg, alignment=RegisteredAlignment([w.scene for w in worlds], grasp_cfg),
                        jaw_open_rad=jaw_open_rad())
