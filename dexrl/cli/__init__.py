"""Command-line entry points: each composes a Hydra config and hands it to plain Python."""

import os
import sys

# what MuJoCo's GL context accepts on Linux (mujoco/rendering/classic/gl_context.py), checked at its import
GL_BACKENDS = ("egl", "osmesa", "glx", "glfw")
GL_SWITCHES = ("", "enable", "enabled", "on", "true", "1", "disable", "disabled", "off", "false", "0")

if sys.platform.startswith("linux"):  # headless rendering (dexrl-eval video=true); MuJoCo reads it at import
    os.environ.setdefault("MUJOCO_GL", "egl")


def refuse_unknown_renderer(prog: str) -> None:
    """Exit as friendly_errors does if MUJOCO_GL names no renderer: the commands that load MuJoCo call this
    before its import, which would refuse it with a traceback."""
    value = os.environ.get("MUJOCO_GL", "")
    if sys.platform.startswith("linux") and value.lower().strip() not in GL_BACKENDS + GL_SWITCHES:
        print(f"{prog}: error: MUJOCO_GL={value} is not a renderer MuJoCo knows: {', '.join(GL_BACKENDS)} (egl, "
              "headless, when it is not set)", file=sys.stderr)
        sys.exit(2)
