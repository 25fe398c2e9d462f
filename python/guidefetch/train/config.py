"""Task configurations for locomotion retraining (one fresh ``default_config(task)`` per task).

Reward terms are named once: the key under ``rewards`` is the function name in the env
(``_reward_<name>``), the config key, and the logged metric (``reward/<name>`` in the CSV).
Every per-step term is ``scale * value * dt`` (so sums over an episode are in reward-seconds).

Tracking threshold (acceptance 2 of issue 8): a gait policy *tracks* when the mean per-step
``tracking_lin_vel`` kernel ``exp(-|v_cmd - v|^2 / sigma)`` reaches ``TRACKING_THRESHOLD_FRAC``
(0.80) of its maximum (1.0) and ``tracking_ang_vel`` does too, measured by a deterministic
evaluation where a fall scores 0 for the rest of the episode. 0.80 is the criterion legged_gym
(Rudin et al. 2022) uses to declare a command range mastered before widening it; with
``sigma = 0.25 (m/s)^2`` it corresponds to an RMS planar velocity error of
``sqrt(0.25 ln(1/0.8)) = 0.24 m/s`` — about the mission's route speed (0.22 m/s), i.e. the gait
follows the commanded direction and pace.

Navigation success: the guider's point reaches within ``goal_radius_m`` (0.20 m, the paper's
navigation condition) of the goal without collision before the time limit; threshold
``NAV_SUCCESS_THRESHOLD`` (0.90) on held-out layouts (seeds disjoint from training).
"""
from __future__ import annotations

import copy

TASKS = ("guider-gait", "fetcher-gait", "guider-nav")
TRACKING_THRESHOLD_FRAC = 0.80
NAV_SUCCESS_THRESHOLD = 0.90
HELDOUT_SEED_OFFSET = 1_000_003   # evaluation layouts use seeds disjoint from training

_PPO = {
    "class_name": "rsl_rl.algorithms.PPO",
    "num_learning_epochs": 5,
    "num_mini_batches": 4,
    "clip_param": 0.2,
    "gamma": 0.99,
    "lam": 0.95,
    "value_loss_coef": 1.0,
    "entropy_coef": 0.01,
    "learning_rate": 1.0e-3,
    "max_grad_norm": 1.0,
    "use_clipped_value_loss": True,
    "schedule": "adaptive",
    "desired_kl": 0.01,
}


def _mlp(hidden, init_std):
    return {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": list(hidden), "activation": "elu",
            "obs_normalization": True,
            "distribution_cfg": {"class_name": "rsl_rl.modules.distribution.GaussianDistribution",
                                 "init_std": init_std, "std_type": "scalar"}}


def _gait(robot: str) -> dict:
    g = robot == "guider"
    return {
        "task": f"{robot}-gait",
        "robot": robot,
        "env": {
            "control_substeps": 4,              # 200 Hz physics, 50 Hz policy (the mission's tick)
            "episode_length_s": 20.0,
            "command_resample_s": 10.0,
            "action_scale_rad": 0.25,           # target = stand pose + scale * action
            "nconmax_per_world": 32, "njmax_per_world": 192,
            # commands (body frame): vx, vy (m/s), yaw rate (rad/s)
            "cmd_vx_mps": [-0.6, 1.0] if g else [-0.5, 0.8],
            "cmd_vy_mps": [-0.4, 0.4] if g else [-0.3, 0.3],
            "cmd_yaw_radps": [-1.0, 1.0] if g else [-0.8, 0.8],
            "cmd_zero_frac": 0.10,              # share of standing commands (the mission stands too)
            "cmd_deadband_mps": 0.10,
            "tracking_sigma": 0.25,
            "base_height_target_m": 0.25 if g else 0.51,   # settled standing height, nominal PD gains
            "feet_air_time_target_s": 0.4 if g else 0.5,
            "term_min_height_frac": 0.5,        # of base_height_target_m
            "term_max_tilt_cos": 0.5,           # projected gravity z above -0.5: tilt > 60 deg
            # domain randomization
            "friction_range": [0.4, 1.25],
            "added_mass_kg": [-1.0, 3.0] if g else [-3.0, 8.0],
            "push_interval_s": 8.0,
            "push_vel_mps": 1.0 if g else 0.5,
            "init_joint_noise_rad": 0.1,
        },
        "rewards": {
            "tracking_lin_vel": 1.0,
            "tracking_ang_vel": 0.5,
            "lin_vel_z": -2.0,
            "ang_vel_xy": -0.05,
            "orientation": -2.0,
            "base_height": -10.0,
            "torques": -0.05,                   # on (tau / tau_max)^2 summed over the legs
            "dof_acc": -2.5e-7,
            "action_rate": -0.01,
            "feet_air_time": 1.0,
            "stand_still": -0.5,
            "termination": -50.0,
        },
        "runner": {
            "num_steps_per_env": 24,
            "save_interval": 50,
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "algorithm": copy.deepcopy(_PPO),
            "actor": _mlp((512, 256, 128), 0.5),
            "critic": {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": [512, 256, 128],
                       "activation": "elu", "obs_normalization": True},
        },
    }


def _nav() -> dict:
    return {
        "task": "guider-nav",
        "robot": "guider",
        "env": {
            "control_dt_s": 0.1,                # 10 Hz planar commands to the gait policy
            "episode_length_s": 30.0,
            "arena_half_m": 4.0,                # square room, walls at +-4 m
            "n_boxes": 5, "n_cylinders": 4,
            "box_half_m": [0.15, 0.5], "cylinder_radius_m": [0.1, 0.35],
            "obstacle_clear_m": 0.7,            # obstacles keep this far from start and goal
            "goal_dist_m": [2.5, 6.5],
            "robot_radius_m": 0.25,             # guider footprint (0.38 x ~0.3 m) as a disc
            "goal_radius_m": 0.20,              # paper 4.3: within 0.20 m of the final waypoint
            "lidar_rays": 180, "lidar_fov_rad": 3.141592653589793, "lidar_range_m": 4.0,
            "lidar_height_m": 0.30,
            # command limits = inside the gait policy's trained command ranges
            "cmd_vx_mps": [-0.2, 0.6], "cmd_vy_mps": [-0.3, 0.3], "cmd_yaw_radps": [-1.0, 1.0],
        },
        "rewards": {
            "progress": 2.0,          # per metre of goal distance reduced
            "goal_reached": 10.0,     # once
            "collision": -10.0,       # once (episode ends)
            "time": -0.05,            # per second
            "action_rate": -0.02,
            "proximity": -0.1,        # per second inside 0.5 m of an obstacle (lidar)
        },
        "runner": {
            "num_steps_per_env": 32,
            "save_interval": 50,
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "algorithm": {**copy.deepcopy(_PPO), "num_mini_batches": 4, "entropy_coef": 0.005,
                          "learning_rate": 5.0e-4},
            "actor": {"class_name": "rsl_rl.models.RNNModel", "rnn_type": "gru", "rnn_hidden_dim": 128,
                      "rnn_num_layers": 1, "hidden_dims": [128, 64], "activation": "elu",
                      "obs_normalization": True,
                      "distribution_cfg": {"class_name": "rsl_rl.modules.distribution.GaussianDistribution",
                                           "init_std": 0.6, "std_type": "scalar"}},
            "critic": {"class_name": "rsl_rl.models.RNNModel", "rnn_type": "gru", "rnn_hidden_dim": 128,
                       "rnn_num_layers": 1, "hidden_dims": [128, 64], "activation": "elu",
                       "obs_normalization": True},
        },
    }


def default_config(task: str) -> dict:
    """A fresh configuration of ``task`` (callers may edit it freely)."""
    if task == "guider-gait":
        return _gait("guider")
    if task == "fetcher-gait":
        return _gait("fetcher")
    if task == "guider-nav":
        return _nav()
    raise ValueError(f"task: expected one of {list(TASKS)}, found {task!r}")
