"""Command-line entry points: each composes a Hydra config and hands it to plain Python."""

import os
import sys

if sys.platform.startswith("linux"):  # headless rendering (dexrl-eval video=true); MuJoCo reads it at import
    os.environ.setdefault("MUJOCO_GL", "egl")
