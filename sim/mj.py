"""The single import point of mujoco.

Offscreen rendering on a headless CPU machine needs EGL (Mesa llvmpipe), and the backend is chosen when
mujoco is first imported, so the environment is set here, before that import, for every module of ours.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco

__all__ = ["mujoco"]
