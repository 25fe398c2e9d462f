"""Physical and simulation constants of the simulation assets (one place, units in names).

Dimensions follow published Unitree Go2 / B2 / Z1 figures where the issue does not fix them;
the issue's own numbers (trunk 0.38 x 0.09 x 0.11 m for the guider, link lengths, masses) win.
Every value here is written into run records by the runner (``sim_config()``).
"""
from __future__ import annotations

import os

# --- integration -------------------------------------------------------------------------------
TIMESTEP_S = 0.005            # 200 Hz physics, the paper's clock
INTEGRATOR = "implicitfast"   # implicit actuator damping (kv) is stable at 5 ms; mujoco_warp supports it
CONE = "elliptic"
# Batched contact sizes for mujoco_warp put_model/make_data (per world). A mission world has at most:
# pads+fingers (4 geoms) x handled cup (4 geoms) box-box up to 8 points each when fully engaged, plus
# cup-on-support (4 geoms x up to 4) and cup-on-floor after a drop (16) -> ~64 worst case. Doubled.
NCONMAX_PER_WORLD = 128
# each elliptic condim-4 contact contributes 4..6 rows (pyramid: 2*(condim-1)); 128 contacts x 6 = 768.
NJMAX_PER_WORLD = 768
# free-root standing worlds (feet on the floor): 4 feet x 1 point, trunk/thigh contacts on a fall
NCONMAX_STANDING_PER_WORLD = 32
NJMAX_STANDING_PER_WORLD = 192
# mujoco_warp (float32) Newton iteration cap, warp backend only; the CPU backend keeps the model's
# 100 iterations at tolerance 1e-8 (float64). Why a cap: one batched step runs the solver loop
# until the LAST of the N worlds converges, and in float32 a grasping world needs up to 6-12
# iterations where a standing one needs 1; every iteration is ~10 kernel launches (~58 us at 360
# worlds on an H200). History (docs/GPU.md, "Newton iteration cap"):
# - cap 3 (the default, since session 2): a mission tick 5.68 -> 4.52 ms on an H200 (first 5000 ticks); against
#   the uncapped warp solve every lift/hold gate value moved by <= 8 um and <= 0.005 deg.
# - cap 2, measured in session 7 and NOT the default: the 360-world mission loop 55.2 -> 49.7 s on an
#   H100 (same call, docs/results/h100_profile_attribution_s7.json), 360/360 successes either way;
#   against the float64 CPU backend on the 180 scripted paper episodes, 180/180 verdicts agree at
#   both caps, but the largest gate-value differences grow from 20 to 75 um (separation) and
#   0.012 to 0.051 deg (tilt), and a carried cup's orientation drifts from the CPU's by 2.5e-4 (a
#   quaternion component) within 8 ticks, beyond the 1e-4 the kernel tests hold the backends to
#   (tests/test_sim_warp.py). The speed is there for who wants it: GUIDEFETCH_WARP_SOLVER_ITERATIONS=2.
# The cross-backend report (tools/cross_backend.py) checks every episode against the float64
# solve; worlds that hit the cap are counted (WarpBackend.solver_cap_hits).
WARP_SOLVER_ITERATIONS = int(os.environ.get("GUIDEFETCH_WARP_SOLVER_ITERATIONS", "3"))
# mujoco_warp constraint Jacobian layout (warp backend only; "auto" is sparse for nv > 32, ours is 38).
# A layout choice for the linear algebra, not a physics setting.
WARP_JACOBIAN = os.environ.get("GUIDEFETCH_WARP_JACOBIAN", "auto")
# Per-world contact / constraint buffers of the warp backend. Every constraint kernel launches over
# nworld x njmax rows, so oversizing costs time on every substep: 64 / 256 ran the first 2500 ticks
# of the 360-world mission at 3242 us/tick against 3326 us/tick with 128 / 768 (H100 profile,
# docs/results/h100_profile_warp_layouts.json; the dense Jacobian was slower, 3555). Largest seen in
# a 360-world mission: 122 constraint rows. A world that overflows either buffer stops the run with
# an error naming it (WarpBackend checks d.overflow every tick); nothing is silently truncated.
WARP_NCONMAX_PER_WORLD = int(os.environ.get("GUIDEFETCH_WARP_NCONMAX", "64"))
WARP_NJMAX_PER_WORLD = int(os.environ.get("GUIDEFETCH_WARP_NJMAX", "256"))
# Box-box contacts on the warp backend: "primitive" is mujoco_warp's port of C MuJoCo's box-box
# collider (mjc_BoxBox, what the CPU backend uses; mujoco_warp selects it when NATIVECCD is
# disabled); "ccd" is mujoco_warp's default, its general convex (GJK/EPA) path, several kernel
# launches per substep. Cylinder-box and mesh-box pairs are convex on both backends either way:
# on the CPU the separation sensor (object_base_probe, a mesh, against the support) keeps its
# distance; the warp device model has no sensors and computes the separation in a kernel.
WARP_BOX_BOX = os.environ.get("GUIDEFETCH_WARP_BOX_BOX", "primitive")
# Finished worlds on the warp backend are parked out of contact: both robot roots this far above
# their final poses and the cup twice as far, re-applied every substep while their state is held
# (warp_kernels._apply_roots). One batched step runs collision and the solver for every world, and
# a finished world frozen mid-grasp (or with its cup on the seat or floor) kept its contacts and
# Newton iterations; the CPU backend simply stops stepping it. A finished world's snapshot rows
# repeat its last active row, so nothing observable changes. 0 disables parking (A/B profiles).
WARP_PARK_DZ_M = float(os.environ.get("GUIDEFETCH_WARP_PARK_DZ_M", "100.0"))
# (the GUIDEFETCH_WARP_* variables exist for benchmarks/profile_warp.py; run records carry
# the values in effect, as every constant here)

# --- collision bits (contype / conaffinity) ------------------------------------------------------
BIT_STATIC = 1    # floor and pickup support (the only scene geoms that collide in a mission)
BIT_OBJECT = 2    # handled cup: its base box, which rests on the support / floor
BIT_GRIPPER = 4   # fingers and pads
BIT_OBJECT_GRASP = 16  # handled cup: body cylinder and handle, touched by the gripper only
BIT_LEGS = 8      # feet/legs/trunk in the free-root (standing) variant only

# --- guider (Go2-class) --------------------------------------------------------------------------
GUIDER_TRUNK_SIZE_M = (0.38, 0.09, 0.11)        # full extents (issue)
GUIDER_TRUNK_MASS_KG = 6.921                    # Go2 trunk
GUIDER_HIP_OFFSET_M = (0.1934, 0.0465, 0.0)     # Go2 hip joint positions from trunk centre
GUIDER_THIGH_OFFSET_Y_M = 0.0955                # lateral hip->thigh offset
GUIDER_THIGH_LENGTH_M = 0.213
GUIDER_CALF_LENGTH_M = 0.213
GUIDER_FOOT_RADIUS_M = 0.022
GUIDER_LINK_MASS_KG = {"hip": 0.678, "thigh": 1.152, "calf": 0.154, "foot": 0.04}
GUIDER_TORQUE_LIMIT_NM = {"hip": 23.7, "thigh": 23.7, "calf": 45.43}
GUIDER_KP_NM_PER_RAD = 40.0
GUIDER_KV_NMS_PER_RAD = 1.0
GUIDER_ARMATURE_KGM2 = 0.01
GUIDER_STAND_Q_RAD = {"hip": 0.0, "thigh": 0.9, "calf": -1.8}
GUIDER_LIDAR_RAYS = 180
GUIDER_LIDAR_FOV_RAD = 3.141592653589793        # planar, 180 rays over 180 deg, ahead

# --- fetcher (B2-class base) ---------------------------------------------------------------------
FETCHER_TRUNK_SIZE_M = (0.70, 0.28, 0.15)   # hips at +-0.3285 lie inside
FETCHER_TRUNK_MASS_KG = 31.0
FETCHER_HIP_OFFSET_M = (0.3285, 0.072, 0.0)
FETCHER_THIGH_OFFSET_Y_M = 0.1185
FETCHER_THIGH_LENGTH_M = 0.35
FETCHER_CALF_LENGTH_M = 0.35
FETCHER_FOOT_RADIUS_M = 0.032
FETCHER_LINK_MASS_KG = {"hip": 2.5, "thigh": 4.0, "calf": 0.75, "foot": 0.1}
FETCHER_TORQUE_LIMIT_NM = {"hip": 200.0, "thigh": 200.0, "calf": 320.0}
FETCHER_KP_NM_PER_RAD = 300.0
FETCHER_KV_NMS_PER_RAD = 8.0
FETCHER_ARMATURE_KGM2 = 0.05
FETCHER_STAND_Q_RAD = {"hip": 0.0, "thigh": 0.8, "calf": -1.5}

# --- arm (Z1-class, 6 DoF) on the fetcher trunk --------------------------------------------------
ARM_MOUNT_M = (0.15, 0.0, 0.075)                # arm base on the trunk top, ahead of centre
ARM_SHOULDER_HEIGHT_M = 0.1035                  # base -> shoulder pitch axis (Z1: 0.0585 + 0.045)
ARM_UPPER_LENGTH_M = 0.35                       # shoulder -> elbow (Z1)
ARM_FORE_LENGTH_M = 0.225                       # elbow -> wrist pitch (Z1)
ARM_WRIST_LENGTH_M = 0.07                       # wrist pitch -> gripper base
GRIPPER_PINCH_OFFSET_M = 0.095                  # gripper base -> pinch point (ee site)
ARM_REACH_M = ARM_UPPER_LENGTH_M + ARM_FORE_LENGTH_M + ARM_WRIST_LENGTH_M + GRIPPER_PINCH_OFFSET_M
ARM_LINK_MASS_KG = {"base": 0.67, "shoulder": 0.6, "upper": 1.2, "fore": 0.8, "wrist1": 0.35,
                    "wrist2": 0.3, "gripper": 0.35}
ARM_TORQUE_LIMIT_NM = (33.0, 33.0, 33.0, 33.0, 33.0, 33.0)   # Z1 joint peak torque
ARM_KP_NM_PER_RAD = (120.0, 150.0, 120.0, 40.0, 30.0, 30.0)
ARM_KV_NMS_PER_RAD = (6.0, 8.0, 6.0, 2.0, 1.5, 1.5)
ARM_ARMATURE_KGM2 = 0.02
ARM_JOINT_NAMES = ("arm_yaw", "arm_shoulder", "arm_elbow", "arm_wrist_pitch", "arm_wrist_roll",
                   "arm_wrist_yaw")
ARM_JOINT_RANGE_RAD = ((-2.6, 2.6), (-1.0, 2.6), (-0.3, 2.9), (-1.8, 1.8), (-1.3, 1.3), (-2.7, 2.7))
# joint-space poses (yaw, shoulder, elbow, wrist pitch, wrist roll, wrist yaw); q = 0 is the arm upright
ARM_STOW_Q_RAD = (0.0, -0.4, 2.6, -0.63, 0.0, 0.0)      # folded over the trunk, gripper level
ARM_STAGE_Q_RAD = (0.0, 0.1, 1.9, -0.43, 0.0, 0.0)      # forward, gripper level, above the handle
ARM_GRAVCOMP = 1.0                                       # Z1-style gravity compensation (body gravcomp)

# --- gripper (parallel, two slide joints, each with a force-limited position servo) --------------
GRIPPER_OPEN_M = 0.030            # per-finger opening: pad faces 60 mm apart when open
GRIPPER_CLOSED_M = 0.0            # command when closing (pads meet at 0; handle stops them)
GRIPPER_KP_N_PER_M = 300.0
GRIPPER_KV_NS_PER_M = 6.0
GRIPPER_FORCE_LIMIT_N = 2.0       # grip force per finger: 40x the 5 g payload's weight at mu = 1
GRIPPER_FINGER_MASS_KG = 0.03
PAD_HALF_SIZE_M = (0.009, 0.003, 0.013)   # along approach, thickness, height
PAD_CONDIM = 4                    # torsional friction keeps the cup from swinging about the pinch axis
PAD_SOLREF = (0.01, 1.0)          # stiff-enough, critically damped (>= 2 * timestep)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)

# --- task object (handled calibration cup) -------------------------------------------------------
OBJECT_SIZE_M = (0.060, 0.074, 0.085)     # diameter, extent along the handle axis, height
CUP_RADIUS_M = 0.030
CUP_HEIGHT_M = 0.085
CUP_WALL_M = 0.003
HANDLE_PROTRUSION_M = 0.014               # 60 + 14 = 74 mm along the handle axis
HANDLE_BAR_HALF_M = (0.003, 0.005, 0.025) # radial, tangential, vertical half sizes
HANDLE_CENTER_Z_M = 0.045                 # bar centre above the cup base
OBJECT_MASS_RANGE_KG = (0.00500, 0.00525)
OBJECT_CONDIM = 4
OBJECT_FRICTION = (1.0, 0.005, 0.0001)    # nominal; perturbation scales the sliding term

# --- perturbations (paper section 5.2) -----------------------------------------------------------
PERTURB_START_MAX_M = 0.010
PERTURB_OBJECT_XY_MAX_M = 0.0015
PERTURB_OBJECT_YAW_MAX_DEG = 0.5
# Sliding friction of pad-object and support-object contacts: +-10 % around 1.0. Calibrated: the
# grasp test passes over this whole range; below ~0.4 the 2 N pinch still holds (margin), so the
# range is narrow by choice (the paper's "narrow calibrated range"), not by necessity.
PERTURB_FRICTION_RANGE = (0.9, 1.1)

# --- route transport -----------------------------------------------------------------------------
CLEARANCE_GUIDER_M = 0.35
CLEARANCE_FETCHER_M = 0.50
STATION_STANDOFF_M = 0.30         # routes may approach their own station to this distance
ROUTE_TOTAL_TOL_REL = 0.05
PARKED_XY_M = (-50.0, -50.0)      # sequential worlds park the guider here, contacts off

# paper Table 2 totals (sum over active robots), metres
PAPER_ROUTE_TOTALS_M = {
    "home": {"sequential": 22.05, "parallel": 24.95},
    "supermarket": {"sequential": 14.86, "parallel": 16.76},
    "hospital": {"sequential": 68.25, "parallel": 40.60},
}
ROUTE_NAMES = ("guider.start_final", "fetcher.start_final", "fetcher.final_pickup",
               "fetcher.start_pickup", "fetcher.pickup_final")   # index = route id (ARCHITECTURE.md)
SCHEDULE_ROUTES = {
    "sequential": ("fetcher.start_final", "fetcher.final_pickup", "fetcher.pickup_final"),
    "parallel": ("guider.start_final", "fetcher.start_pickup", "fetcher.pickup_final"),
}


def sim_config() -> dict:
    """JSON-serializable snapshot of the constants above (for run records)."""
    g = globals()
    return {k.lower(): (list(v) if isinstance(v, tuple) else v) for k, v in g.items()
            if k.isupper() and isinstance(v, (int, float, str, tuple, dict))}
