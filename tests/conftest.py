"""Test-wide setup: headless off-screen rendering (must precede the first ``import mujoco``)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
