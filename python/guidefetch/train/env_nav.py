"""Guider navigation: planar commands from 180 lidar rays and an 11-element state, on randomized
obstacle layouts — the rsl-rl ``VecEnv`` adapter for the recurrent (GRU) actor-critic.

Abstraction (documented choice, issue 8): the guider is a *kinematic point robot* (a disc of
``robot_radius_m``) whose planar velocity follows the commanded ``(vx, vy, yaw rate)`` through a
first-order lag of ``cmd_lag_s`` — the response of the trained gait policy that would execute these
commands. This keeps the task trainable in minutes; the commands are what the gait policy consumes
(its ``command`` observation), so the two policies compose in the mission.

Lidar: 180 planar rays over 180 deg ahead (``GUIDER_LIDAR_RAYS`` / ``GUIDER_LIDAR_FOV_RAD``), cast with
``mujoco_warp.rays`` on CUDA (``mj_multiRay`` on CPU) against a MuJoCo world per env: four static walls
and mocap obstacle bodies (boxes, cylinders) placed per world by writing ``mocap_pos``/``mocap_quat``.
Unused obstacles sink below the floor. Collision is the analytic disc-vs-obstacle distance.

Observation ``policy`` (191) in order :data:`OBS_LAYOUT`: lidar distances (m, clipped at the range),
then the 11-element state: goal distance (m), cos and sin of the goal bearing in the body frame,
base velocity (vx, vy body frame m/s, yaw rate rad/s), body orientation (cos yaw, sin yaw), previous
action (3, in [-1, 1]). Action (3) in [-1, 1] maps linearly to the command limits.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from guidefetch.train.physics import make_physics

STATE_LAYOUT = (("goal_dist_m", 1), ("goal_bearing_cos_sin", 2), ("base_vel_b", 3),
                ("yaw_cos_sin", 2), ("last_action", 3))
STATE_DIM = sum(n for _, n in STATE_LAYOUT)   # 11 (paper 4.3)
CMD_LAG_S = 0.15


def nav_xml(cfg_env: dict) -> str:
    """The ray-cast world: walls (static) and mocap obstacles with fixed per-index sizes."""
    a = cfg_env["arena_half_m"]
    walls = []
    for i, (x, y, hx, hy) in enumerate([(a + 0.1, 0, 0.1, a + 0.2), (-a - 0.1, 0, 0.1, a + 0.2),
                                        (0, a + 0.1, a + 0.2, 0.1), (0, -a - 0.1, a + 0.2, 0.1)]):
        walls.append(f'<geom name="wall{i}" type="box" pos="{x} {y} 0.5" size="{hx} {hy} 0.5" '
                     'contype="0" conaffinity="0"/>')
    obs = []
    b_lo, b_hi = cfg_env["box_half_m"]
    for i in range(cfg_env["n_boxes"]):
        u = i / max(cfg_env["n_boxes"] - 1, 1)
        hx = b_lo + u * (b_hi - b_lo)
        hy = b_lo + (1 - u) * (b_hi - b_lo)
        obs.append(f'<body name="box{i}" mocap="true" pos="0 0 -10"><geom type="box" size="{hx:.4f} {hy:.4f} 0.5" '
                   f'contype="0" conaffinity="0"/></body>')
    c_lo, c_hi = cfg_env["cylinder_radius_m"]
    for i in range(cfg_env["n_cylinders"]):
        u = i / max(cfg_env["n_cylinders"] - 1, 1)
        r = c_lo + u * (c_hi - c_lo)
        obs.append(f'<body name="cyl{i}" mocap="true" pos="0 0 -10"><geom type="cylinder" size="{r:.4f} 0.5" '
                   f'contype="0" conaffinity="0"/></body>')
    return f"""<mujoco model="guidefetch_nav">
  <option timestep="0.005"/>
  <worldbody>
    {"".join(walls)}
    {"".join(obs)}
    <body name="probe" pos="0 0 -20"><joint name="probe" type="slide" axis="0 0 1"/>
      <geom type="sphere" size="0.01" contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>"""


class NavEnv(VecEnv):
    """Batched point-robot navigation with lidar (see module docstring)."""

    def __init__(self, cfg: dict, num_envs: int, device: str = "cpu", seed: int = 0):
        self.cfg = cfg
        e = self.ecfg = cfg["env"]
        self.num_envs = num_envs
        self.num_actions = 3
        self.mjm = mujoco.MjModel.from_xml_string(nav_xml(e))
        self.physics = make_physics(self.mjm, num_envs, device, 1, 4, 16)
        self.device = dev = self.physics.mocap_pos.device
        self.dt = e["control_dt_s"]
        self.max_episode_length = int(round(e["episode_length_s"] / self.dt))
        self.gen = torch.Generator(device=dev)
        self.gen.manual_seed(int(seed))
        nb, nc = e["n_boxes"], e["n_cylinders"]
        self.n_obst = nb + nc
        m = self.mjm
        half = []
        for i in range(nb):
            g = m.body_geomadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"box{i}")]
            half.append(m.geom_size[g][:2])
        self.box_half = torch.tensor(np.array(half), dtype=torch.float32, device=dev).reshape(nb, 2)
        rad = [m.geom_size[m.body_geomadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"cyl{i}")]][0]
               for i in range(nc)]
        self.cyl_r = torch.tensor(rad, dtype=torch.float32, device=dev)
        self.n_rays = e["lidar_rays"]
        fov = e["lidar_fov_rad"]
        self.ray_angles = torch.linspace(-fov / 2, fov / 2, self.n_rays, device=dev)
        lo = torch.tensor([e["cmd_vx_mps"][0], e["cmd_vy_mps"][0], e["cmd_yaw_radps"][0]], device=dev)
        hi = torch.tensor([e["cmd_vx_mps"][1], e["cmd_vy_mps"][1], e["cmd_yaw_radps"][1]], device=dev)
        self.cmd_lo, self.cmd_hi = lo, hi
        n = num_envs
        z = lambda *s: torch.zeros((n, *s), dtype=torch.float32, device=dev)  # noqa: E731
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.xy, self.yaw, self.vel_b, self.goal = z(2), z(), z(3), z(2)
        self.actions, self.last_actions = z(3), z(3)
        self.obst_xy, self.obst_yaw = z(self.n_obst, 2), z(self.n_obst)
        self.obst_on = torch.zeros((n, self.n_obst), dtype=torch.bool, device=dev)
        self.reward_names = list(cfg["rewards"])
        self._episodes = torch.zeros((), device=dev)
        self._goals = torch.zeros((), device=dev)
        self._collisions = torch.zeros((), device=dev)
        self._reset_envs(torch.arange(n, device=dev))
        self.obs = self._observations()

    def reseed(self, seed: int):
        self.gen.manual_seed(int(seed))

    def _rand(self, shape, lo, hi):
        return lo + (hi - lo) * torch.rand(shape, generator=self.gen, device=self.device)

    # --- layout -----------------------------------------------------------------------------------------
    def _reset_envs(self, ids: torch.Tensor):
        if len(ids) == 0:
            return
        e, k, a = self.ecfg, len(ids), self.ecfg["arena_half_m"]
        margin = e["robot_radius_m"] + 0.2
        start = self._rand((k, 2), -a + margin, a - margin)
        # goal: first of 16 candidate directions/distances that lies inside the arena
        ang = self._rand((k, 16), -math.pi, math.pi)
        dist = self._rand((k, 16), *e["goal_dist_m"])
        cand = start[:, None, :] + dist[..., None] * torch.stack([torch.cos(ang), torch.sin(ang)], -1)
        ok = (cand.abs() < a - margin).all(-1)
        first = torch.where(ok.any(1), ok.float().argmax(1), torch.zeros(k, dtype=torch.long, device=self.device))
        goal = cand[torch.arange(k, device=self.device), first].clamp(-a + margin, a - margin)
        oxy = self._rand((k, self.n_obst, 2), -a + 0.3, a - 0.3)
        oyaw = self._rand((k, self.n_obst), -math.pi, math.pi)
        self.obst_xy[ids], self.obst_yaw[ids] = oxy, oyaw
        self.obst_on[ids] = True
        # obstacles keep clear of start and goal (else they are removed from this layout)
        d_s = self._obstacle_dist(start, ids)
        d_g = self._obstacle_dist(goal, ids)
        self.obst_on[ids] = (d_s > e["obstacle_clear_m"]) & (d_g > e["obstacle_clear_m"])
        self.xy[ids] = start
        self.goal[ids] = goal
        to_goal = goal - start
        self.yaw[ids] = torch.atan2(to_goal[:, 1], to_goal[:, 0]) + self._rand(k, -math.pi, math.pi)
        self.vel_b[ids] = 0.0
        self.actions[ids] = 0.0
        self.last_actions[ids] = 0.0
        self.episode_length_buf[ids] = 0
        self.prev_goal_dist = torch.linalg.norm(self.goal - self.xy, dim=1)
        p = self.physics
        pos = torch.zeros((k, self.n_obst, 3), device=self.device)
        pos[..., :2] = oxy
        pos[..., 2] = torch.where(self.obst_on[ids], 0.5, -10.0)
        p.mocap_pos[ids] = pos
        q = torch.zeros((k, self.n_obst, 4), device=self.device)
        q[..., 0], q[..., 3] = torch.cos(oyaw / 2), torch.sin(oyaw / 2)
        p.mocap_quat[ids] = q
        p.kinematics()

    def _obstacle_dist(self, pt: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        """Planar distance ``(k, n_obst)`` from points ``pt (k, 2)`` to each obstacle's boundary."""
        nb = self.box_half.shape[0]
        rel = pt[:, None, :] - self.obst_xy[ids]
        c, s = torch.cos(self.obst_yaw[ids]), torch.sin(self.obst_yaw[ids])
        lx = c * rel[..., 0] + s * rel[..., 1]
        ly = -s * rel[..., 0] + c * rel[..., 1]
        qb = torch.stack([lx[:, :nb].abs() - self.box_half[:, 0], ly[:, :nb].abs() - self.box_half[:, 1]], -1)
        d_box = torch.linalg.norm(qb.clamp(min=0), dim=-1) + qb.max(-1).values.clamp(max=0)
        d_cyl = torch.linalg.norm(rel[:, nb:], dim=-1) - self.cyl_r
        return torch.cat([d_box, d_cyl], dim=1)

    def _clearance(self) -> torch.Tensor:
        """Distance from the robot centre to the nearest obstacle or wall, ``(num_envs,)``."""
        all_ids = torch.arange(self.num_envs, device=self.device)
        d = self._obstacle_dist(self.xy, all_ids)
        d = torch.where(self.obst_on, d, torch.full_like(d, 1e3)).min(1).values
        wall = self.ecfg["arena_half_m"] - self.xy.abs().max(1).values
        return torch.minimum(d, wall)

    # --- observations -----------------------------------------------------------------------------------
    def lidar(self) -> torch.Tensor:
        e = self.ecfg
        pnt = torch.zeros((self.num_envs, 3), device=self.device)
        pnt[:, :2] = self.xy
        pnt[:, 2] = e["lidar_height_m"]
        th = self.yaw[:, None] + self.ray_angles[None, :]
        vec = torch.stack([torch.cos(th), torch.sin(th), torch.zeros_like(th)], dim=-1)
        return self.physics.rays(pnt, vec, e["lidar_range_m"])

    def state(self) -> torch.Tensor:
        to_goal = self.goal - self.xy
        dist = torch.linalg.norm(to_goal, dim=1)
        bearing = torch.atan2(to_goal[:, 1], to_goal[:, 0]) - self.yaw
        return torch.cat([dist[:, None], torch.cos(bearing)[:, None], torch.sin(bearing)[:, None], self.vel_b,
                          torch.cos(self.yaw)[:, None], torch.sin(self.yaw)[:, None], self.actions], dim=1)

    def _observations(self) -> torch.Tensor:
        self.scan = self.lidar()
        return torch.cat([self.scan, self.state()], dim=1)

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self.obs}, batch_size=[self.num_envs], device=self.device)

    def commands_from_actions(self, a: torch.Tensor) -> torch.Tensor:
        return self.cmd_lo + (a.clamp(-1, 1) + 1) * 0.5 * (self.cmd_hi - self.cmd_lo)

    def step(self, actions: torch.Tensor):
        e, r = self.ecfg, self.cfg["rewards"]
        self.last_actions = self.actions.clone()
        self.actions = actions.to(self.device).clamp(-1.0, 1.0)
        cmd = self.commands_from_actions(self.actions)
        self.vel_b += (cmd - self.vel_b) * min(1.0, self.dt / CMD_LAG_S)
        c, s = torch.cos(self.yaw), torch.sin(self.yaw)
        self.xy = self.xy + self.dt * torch.stack([c * self.vel_b[:, 0] - s * self.vel_b[:, 1],
                                                   s * self.vel_b[:, 0] + c * self.vel_b[:, 1]], dim=1)
        self.yaw = torch.remainder(self.yaw + self.dt * self.vel_b[:, 2] + math.pi, 2 * math.pi) - math.pi
        self.episode_length_buf += 1
        dist = torch.linalg.norm(self.goal - self.xy, dim=1)
        reached = dist < e["goal_radius_m"]
        collided = (self._clearance() < e["robot_radius_m"]) & ~reached
        time_outs = (self.episode_length_buf >= self.max_episode_length) & ~reached & ~collided
        terms = {
            "progress": r["progress"] * (self.prev_goal_dist - dist),
            "goal_reached": r["goal_reached"] * reached.float(),
            "collision": r["collision"] * collided.float(),
            "time": r["time"] * self.dt * torch.ones_like(dist),
            "action_rate": r["action_rate"] * torch.sum((self.actions - self.last_actions) ** 2, dim=1),
            "proximity": r["proximity"] * self.dt * (self.scan.min(1).values < 0.5).float(),
        }
        rew = torch.zeros_like(dist)
        log = {}
        for k in self.reward_names:
            rew += terms[k]
            log[f"reward/{k}"] = terms[k].mean()
        dones = reached | collided | time_outs
        self.last_reached, self.last_collided, self.last_dones = reached, collided, dones
        self._episodes += dones.sum()
        self._goals += reached.sum()
        self._collisions += collided.sum()
        log["metric/goal_dist_m"] = dist.mean()
        self.prev_goal_dist = dist
        self._reset_envs(torch.nonzero(dones).flatten())
        self.prev_goal_dist = torch.linalg.norm(self.goal - self.xy, dim=1)
        self.obs = self._observations()
        return self.get_observations(), rew, dones.long(), {"time_outs": time_outs.float(), "log": log}

    def pop_episode_metrics(self) -> dict:
        """Success and collision rates over the episodes finished since the last call."""
        n = float(self._episodes)
        out = {"metric/success_rate": float(self._goals) / n if n else float("nan"),
               "metric/collision_rate": float(self._collisions) / n if n else float("nan"),
               "metric/episodes": n}
        self._episodes.zero_(), self._goals.zero_(), self._collisions.zero_()
        return out

    @torch.inference_mode()
    def evaluate(self, policy, reset_policy, seed: int) -> dict:
        """Deterministic rollouts on held-out layouts (``seed``): each world's first episode counts."""
        self.reseed(seed)
        self._reset_envs(torch.arange(self.num_envs, device=self.device))
        self.obs = self._observations()
        reset_policy(None)
        obs = self.get_observations()
        open_ = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        success = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        collide = torch.zeros_like(success)
        for _ in range(self.max_episode_length):
            obs, _, dones, _ = self.step(policy(obs))
            success |= open_ & self.last_reached
            collide |= open_ & self.last_collided
            open_ &= ~self.last_dones
            reset_policy(dones)
            if not open_.any():
                break
        return {"eval_success_rate": float(success.float().mean()),
                "eval_collision_rate": float(collide.float().mean()),
                "eval_layouts": self.num_envs, "eval_seed": int(seed)}
