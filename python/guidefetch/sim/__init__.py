"""Simulation: MJCF robots and scenes, backends (C MuJoCo CPU, mujoco-warp GPU), controllers, batch runner."""
