"""MJCF of the two robots, generated from :mod:`guidefetch.sim.constants`.

- guider: Go2-class quadruped (trunk, 4 x hip/thigh/calf, foot spheres, planar lidar site).
- fetcher: B2-class quadruped with a Z1-class 6-DoF arm and a parallel two-finger gripper whose
  pads are the separate geoms ``fetcher_pad_left`` / ``fetcher_pad_right``; end-effector site
  ``fetcher_ee`` sits at the pinch point between the pads (site x = approach axis, y = finger
  opening axis, z = x cross y).

``root="mocap"`` (mission): the trunk belongs to the mocap body ``<robot>_root``; the runner
transports it, and trunk/leg/arm geoms have contype = conaffinity = 0 (collision response of
the transported root is off; only the fingers/pads collide). ``root="free"``: the root body has a
free joint and feet/legs collide with the floor (standing test). Every name is prefixed with the
robot id. Joint order per leg: hip (abduction, x), thigh (pitch, y), calf (pitch, y); legs FL, FR,
RL, RR; actuators follow joint order, then the arm (6), then the two fingers.
"""
from __future__ import annotations

import math

from guidefetch.sim import constants as C

LEGS = (("FL", 1, 1), ("FR", 1, -1), ("RL", -1, 1), ("RR", -1, -1))
_LEG_RGBA = "0.25 0.25 0.28 1"


def _f(*v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _coll(collide: bool, contype: int = C.BIT_LEGS, conaffinity: int = C.BIT_STATIC) -> str:
    return f'contype="{contype}" conaffinity="{conaffinity}"' if collide else 'contype="0" conaffinity="0"'


def stand_height_m(robot: str) -> float:
    """Root (trunk centre) height above the floor in the nominal standing pose."""
    if robot == "guider":
        q, L1, L2, r = C.GUIDER_STAND_Q_RAD, C.GUIDER_THIGH_LENGTH_M, C.GUIDER_CALF_LENGTH_M, C.GUIDER_FOOT_RADIUS_M
    else:
        q, L1, L2, r = C.FETCHER_STAND_Q_RAD, C.FETCHER_THIGH_LENGTH_M, C.FETCHER_CALF_LENGTH_M, C.FETCHER_FOOT_RADIUS_M
    return L1 * math.cos(q["thigh"]) + L2 * math.cos(q["thigh"] + q["calf"]) + r


def _legs(p: str, hip, thigh_y, L1, L2, foot_r, masses, radii, collide: bool) -> str:
    out = []
    for leg, sx, sy in LEGS:
        hr, tr, cr = radii
        out.append(f"""
      <body name="{p}_{leg}_hip" pos="{_f(sx * hip[0], sy * hip[1], hip[2])}">
        <joint name="{p}_{leg}_hip_joint" class="{p}_hip"/>
        <geom name="{p}_{leg}_hip_geom" type="cylinder" size="{_f(hr, hr * 0.8)}" quat="0.7071068 0.7071068 0 0" mass="{masses['hip']}" rgba="{_LEG_RGBA}" {_coll(False)}/>
        <body name="{p}_{leg}_thigh" pos="{_f(0, sy * thigh_y, 0)}">
          <joint name="{p}_{leg}_thigh_joint" class="{p}_thigh"/>
          <geom name="{p}_{leg}_thigh_geom" type="capsule" fromto="0 0 0 0 0 {-L1:.6g}" size="{tr}" mass="{masses['thigh']}" rgba="0.35 0.35 0.4 1" {_coll(collide)}/>
          <body name="{p}_{leg}_calf" pos="0 0 {-L1:.6g}">
            <joint name="{p}_{leg}_calf_joint" class="{p}_calf"/>
            <geom name="{p}_{leg}_calf_geom" type="capsule" fromto="0 0 0 0 0 {-L2 + foot_r:.6g}" size="{cr}" mass="{masses['calf']}" rgba="{_LEG_RGBA}" {_coll(False)}/>
            <geom name="{p}_{leg}_foot" type="sphere" pos="0 0 {-L2:.6g}" size="{foot_r}" mass="{masses['foot']}" rgba="0.1 0.1 0.1 1" friction="1.0 0.02 0.001" {_coll(collide)}/>
          </body>
        </body>
      </body>""")
    return "".join(out)


def _leg_defaults(p: str, kp: float, kv: float, torque: dict, armature: float) -> str:
    return f"""
    <default class="{p}_hip"><joint axis="1 0 0" range="-1.05 1.05" armature="{armature}" damping="0.1" frictionloss="0.1"/>
      <position kp="{kp}" kv="{kv}" forcerange="{-torque['hip']} {torque['hip']}" ctrlrange="-1.05 1.05"/></default>
    <default class="{p}_thigh"><joint axis="0 1 0" range="-1.57 3.49" armature="{armature}" damping="0.1" frictionloss="0.1"/>
      <position kp="{kp}" kv="{kv}" forcerange="{-torque['thigh']} {torque['thigh']}" ctrlrange="-1.57 3.49"/></default>
    <default class="{p}_calf"><joint axis="0 1 0" range="-2.72 -0.84" armature="{armature}" damping="0.1" frictionloss="0.1"/>
      <position kp="{kp}" kv="{kv}" forcerange="{-torque['calf']} {torque['calf']}" ctrlrange="-2.72 -0.84"/></default>"""


def _root_open(p: str, root: str, pos, height: float) -> str:
    if root == "mocap":
        return f'<body name="{p}_root" mocap="true" pos="{_f(pos[0], pos[1], height)}" quat="{_f(*pos[2])}">'
    return (f'<body name="{p}_root" pos="{_f(pos[0], pos[1], height + 0.02)}" quat="{_f(*pos[2])}">'
            f'<freejoint name="{p}_root_joint"/>')


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


# ---------------------------------------------------------------------------------------------
def guider_xml(root: str = "mocap", pose=(0.0, 0.0, 0.0)) -> dict[str, str]:
    """MJCF fragments of the guider: ``default``, ``body``, ``actuator`` (pose = x, y, yaw)."""
    p = "guider"
    collide = root == "free"
    hx, hy, hz = (s / 2 for s in C.GUIDER_TRUNK_SIZE_M)
    defaults = _leg_defaults(p, C.GUIDER_KP_NM_PER_RAD, C.GUIDER_KV_NMS_PER_RAD,
                             C.GUIDER_TORQUE_LIMIT_NM, C.GUIDER_ARMATURE_KGM2)
    body = f"""
    {_root_open(p, root, (pose[0], pose[1], yaw_quat(pose[2])), stand_height_m(p))}
      <geom name="{p}_trunk" type="box" size="{_f(hx, hy, hz)}" mass="{C.GUIDER_TRUNK_MASS_KG}" rgba="0.85 0.85 0.9 1" {_coll(collide)}/>
      <geom name="{p}_head" type="box" size="0.03 0.04 0.035" pos="{_f(hx + 0.02, 0, 0.01)}" mass="0.001" rgba="0.2 0.2 0.2 1" {_coll(False)}/>
      <site name="{p}_lidar" pos="{_f(hx + 0.04, 0, 0.03)}" size="0.01" rgba="1 0.2 0.2 1"/>
      <site name="{p}_imu" pos="0 0 0" size="0.005"/>
      {_legs(p, C.GUIDER_HIP_OFFSET_M, C.GUIDER_THIGH_OFFSET_Y_M, C.GUIDER_THIGH_LENGTH_M,
             C.GUIDER_CALF_LENGTH_M, C.GUIDER_FOOT_RADIUS_M, C.GUIDER_LINK_MASS_KG, (0.046, 0.0245, 0.013), collide)}
    </body>"""
    act = "".join(f'\n    <position name="{p}_{leg}_{j}" joint="{p}_{leg}_{j}_joint" class="{p}_{j}"/>'
                  for leg, _, _ in LEGS for j in ("hip", "thigh", "calf"))
    return {"default": defaults, "body": body, "actuator": act}


def _arm(p: str) -> str:
    m = C.ARM_LINK_MASS_KG
    L_up, L_fore, L_wr, L_pinch = (C.ARM_UPPER_LENGTH_M, C.ARM_FORE_LENGTH_M, C.ARM_WRIST_LENGTH_M,
                                   C.GRIPPER_PINCH_OFFSET_M)
    rng = C.ARM_JOINT_RANGE_RAD
    names = C.ARM_JOINT_NAMES
    ph = C.PAD_HALF_SIZE_M  # (along approach, thickness, height)
    # gripper body frame: link axis +z (approach), finger opening +-y, pad height along x
    pad_size = _f(ph[2], ph[1], ph[0])
    g_coll = f'contype="{C.BIT_GRIPPER}" conaffinity="{C.BIT_OBJECT_GRASP | C.BIT_STATIC}"'
    pad_attr = (f'{g_coll} condim="{C.PAD_CONDIM}" friction="1.0 0.005 0.0001" '
                f'solref="{_f(*C.PAD_SOLREF)}" solimp="{_f(*C.PAD_SOLIMP)}" priority="1"')
    beam_y = 2 * ph[1] + 0.003
    beam_len = (L_pinch + ph[0] - 0.03) / 2
    beam_z = 0.03 + beam_len

    def finger(side: str, s: int) -> str:
        return f"""
                      <body name="{p}_finger_{side}" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 0">
                        <joint name="{p}_finger_{side}_joint" type="slide" axis="0 {s} 0" range="0 {C.GRIPPER_OPEN_M}" armature="0.005" damping="0.5"/>
                        <geom name="{p}_pad_{side}" type="box" size="{pad_size}" pos="{_f(0, s * ph[1], L_pinch)}" mass="{C.GRIPPER_FINGER_MASS_KG / 2}" rgba="0.9 0.5 0.1 1" {pad_attr}/>
                        <geom name="{p}_finger_{side}_beam" type="box" size="{_f(0.008, 0.003, beam_len)}" pos="{_f(0, s * beam_y, beam_z)}" mass="{C.GRIPPER_FINGER_MASS_KG / 2}" rgba="0.3 0.3 0.3 1" {g_coll} condim="3"/>
                      </body>"""

    mx, my, mz = C.ARM_MOUNT_M
    return f"""
      <body name="{p}_arm_base" gravcomp="{C.ARM_GRAVCOMP}" pos="{_f(mx, my, mz)}">
        <joint name="{p}_{names[0]}" axis="0 0 1" range="{_f(*rng[0])}" class="{p}_arm"/>
        <geom type="cylinder" size="0.045 0.03" pos="0 0 0.03" mass="{m['base']}" rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0"/>
        <body name="{p}_arm_upper" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 {C.ARM_SHOULDER_HEIGHT_M}">
          <joint name="{p}_{names[1]}" axis="0 1 0" range="{_f(*rng[1])}" class="{p}_arm"/>
          <geom type="cylinder" size="0.04 0.035" quat="0.7071068 0.7071068 0 0" mass="{m['shoulder']}" rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0"/>
          <geom type="capsule" fromto="0 0 0 0 0 {L_up}" size="0.03" mass="{m['upper']}" rgba="0.7 0.7 0.72 1" contype="0" conaffinity="0"/>
          <body name="{p}_arm_fore" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 {L_up}">
            <joint name="{p}_{names[2]}" axis="0 1 0" range="{_f(*rng[2])}" class="{p}_arm"/>
            <geom type="capsule" fromto="0 0 0 0 0 {L_fore}" size="0.025" mass="{m['fore']}" rgba="0.7 0.7 0.72 1" contype="0" conaffinity="0"/>
            <body name="{p}_arm_wrist1" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 {L_fore}">
              <joint name="{p}_{names[3]}" axis="0 1 0" range="{_f(*rng[3])}" class="{p}_arm_wrist"/>
              <geom type="cylinder" size="0.028 0.025" quat="0.7071068 0.7071068 0 0" mass="{m['wrist1']}" rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0"/>
              <body name="{p}_arm_wrist2" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 {L_wr / 2}">
                <joint name="{p}_{names[4]}" axis="1 0 0" range="{_f(*rng[4])}" class="{p}_arm_wrist"/>
                <geom type="capsule" fromto="0 0 -0.03 0 0 {L_wr / 2}" size="0.024" mass="{m['wrist2']}" rgba="0.7 0.7 0.72 1" contype="0" conaffinity="0"/>
                <body name="{p}_gripper" gravcomp="{C.ARM_GRAVCOMP}" pos="0 0 {L_wr / 2}">
                  <joint name="{p}_{names[5]}" axis="0 0 1" range="{_f(*rng[5])}" class="{p}_arm_wrist"/>
                  <geom name="{p}_palm" type="box" size="0.02 0.03 0.015" pos="0 0 0.015" mass="{m['gripper']}" rgba="0.2 0.2 0.22 1" {g_coll}/>
                  <site name="{p}_ee" pos="0 0 {L_pinch}" quat="0.7071068 0 -0.7071068 0" size="0.006" rgba="0 1 0 1"/>
                  {finger("left", 1)}{finger("right", -1)}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>"""


def fetcher_xml(root: str = "mocap", pose=(0.0, 0.0, 0.0)) -> dict[str, str]:
    """MJCF fragments of the fetcher (base + arm + gripper): ``default``, ``body``, ``actuator``."""
    p = "fetcher"
    collide = root == "free"
    hx, hy, hz = (s / 2 for s in C.FETCHER_TRUNK_SIZE_M)
    defaults = _leg_defaults(p, C.FETCHER_KP_NM_PER_RAD, C.FETCHER_KV_NMS_PER_RAD,
                             C.FETCHER_TORQUE_LIMIT_NM, C.FETCHER_ARMATURE_KGM2)
    defaults += f"""
    <default class="{p}_arm"><joint armature="{C.ARM_ARMATURE_KGM2}" damping="0.5"/></default>
    <default class="{p}_arm_wrist"><joint armature="{C.ARM_ARMATURE_KGM2 / 2}" damping="0.2"/></default>"""
    body = f"""
    {_root_open(p, root, (pose[0], pose[1], yaw_quat(pose[2])), stand_height_m(p))}
      <geom name="{p}_trunk" type="box" size="{_f(hx, hy, hz)}" mass="{C.FETCHER_TRUNK_MASS_KG}" rgba="0.95 0.8 0.2 1" {_coll(collide)}/>
      <site name="{p}_imu" pos="0 0 0" size="0.005"/>
      {_legs(p, C.FETCHER_HIP_OFFSET_M, C.FETCHER_THIGH_OFFSET_Y_M, C.FETCHER_THIGH_LENGTH_M,
             C.FETCHER_CALF_LENGTH_M, C.FETCHER_FOOT_RADIUS_M, C.FETCHER_LINK_MASS_KG, (0.07, 0.04, 0.022), collide)}
      {_arm(p)}
    </body>"""
    act = "".join(f'\n    <position name="{p}_{leg}_{j}" joint="{p}_{leg}_{j}_joint" class="{p}_{j}"/>'
                  for leg, _, _ in LEGS for j in ("hip", "thigh", "calf"))
    for i, n in enumerate(C.ARM_JOINT_NAMES):
        lim = C.ARM_TORQUE_LIMIT_NM[i]
        act += (f'\n    <position name="{p}_{n}" joint="{p}_{n}" kp="{C.ARM_KP_NM_PER_RAD[i]}" '
                f'kv="{C.ARM_KV_NMS_PER_RAD[i]}" forcerange="{-lim} {lim}" ctrlrange="{_f(*C.ARM_JOINT_RANGE_RAD[i])}"/>')
    for side in ("left", "right"):
        act += (f'\n    <position name="{p}_finger_{side}" joint="{p}_finger_{side}_joint" kp="{C.GRIPPER_KP_N_PER_M}" '
                f'kv="{C.GRIPPER_KV_NS_PER_M}" forcerange="{-C.GRIPPER_FORCE_LIMIT_N} {C.GRIPPER_FORCE_LIMIT_N}" '
                f'ctrlrange="-0.02 {C.GRIPPER_OPEN_M}"/>')
    return {"default": defaults, "body": body, "actuator": act}


def stand_ctrl(model, robot: str):
    """Actuator targets (numpy, model.nu) holding ``robot``'s legs in the standing pose; others 0."""
    import numpy as np
    import mujoco
    q = C.GUIDER_STAND_Q_RAD if robot == "guider" else C.FETCHER_STAND_Q_RAD
    ctrl = np.zeros(model.nu)
    for leg, _, _ in LEGS:
        for j in ("hip", "thigh", "calf"):
            a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{robot}_{leg}_{j}")
            if a >= 0:
                ctrl[a] = q[j]
    return ctrl
