"""Locomotion retraining with rsl-rl on mujoco-warp (optional extra ``train``)."""
