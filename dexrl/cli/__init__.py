"""Command-line entry points: each composes a Hydra config and hands it to plain Python."""

import os
import sys
from pathlib import Path

# what MuJoCo's GL context accepts on Linux, which it checks at import with a traceback for anything else
GL_BACKENDS = ("egl", "osmesa", "glx", "glfw")
GL_SWITCHES = ("", "enable", "enabled", "on", "true", "1", "disable", "disabled", "off", "false", "0")

if sys.platform.startswith("linux"):  # headless rendering (dexrl-eval video=true); MuJoCo reads it at import
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"].lower().strip() not in GL_BACKENDS + GL_SWITCHES:
        prog = Path(sys.argv[0]).name if sys.argv[0] != "-m" else "dexrl"  # python -m: not known yet
        print(f"{prog}: error: MUJOCO_GL={os.environ['MUJOCO_GL']} is not a renderer MuJoCo "
              f"knows: {', '.join(GL_BACKENDS)} (egl, headless, when it is not set)", file=sys.stderr)
        sys.exit(2)
