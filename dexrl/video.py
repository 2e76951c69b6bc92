"""Videos of a policy's episodes: rendered headless with mujoco.Renderer, each frame captioned with the
step and the episode's success flag, written as H.264 MP4 by imageio's own ffmpeg (imageio-ffmpeg).

MuJoCo chooses its OpenGL backend when it is first imported, from MUJOCO_GL:
the dexrl CLI sets MUJOCO_GL=egl unless it is set; from Python, set it (egl or
osmesa) before importing mujoco or dexrl.
"""

import os
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from .config import refuse_bad_values
from .envs import AdroitEnv

SUCCESS_GREEN = (60, 220, 60)


def _check_backend() -> None:
    """Refuse a MuJoCo without a usable OpenGL backend (MUJOCO_GL is the user's setting: a ValueError)."""
    backend = getattr(mujoco, "GLContext", None)
    module = getattr(backend, "__module__", "")
    if backend is None or not module.startswith(("mujoco.egl", "mujoco.osmesa", "mujoco.glfw", "mujoco.cgl")):
        raise ValueError("MuJoCo has no OpenGL backend for rendering: set MUJOCO_GL=egl (or osmesa) before "
                         "importing mujoco")
    if module.startswith("mujoco.glfw") and not os.environ.get("DISPLAY"):
        raise ValueError("MuJoCo renders with glfw, which needs a display: set MUJOCO_GL=egl (or osmesa) before "
                         "importing mujoco (the dexrl CLI does)")


def caption(frame: np.ndarray, step: int, horizon: int, success: bool) -> np.ndarray:
    """frame with "step k/H" and the success flag in its top-left corner."""
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    size = max(12, frame.shape[0] // 16)
    font = ImageFont.load_default(size=size)
    lines = [(f"step {step}/{horizon}", "white"),
             ("success" if success else "no success yet", SUCCESS_GREEN if success else "white")]
    pad = max(2, size // 4)
    width = max(draw.textlength(text, font=font) for text, _ in lines)
    draw.rectangle((0, 0, width + 2 * pad, 2 * (size + pad) + pad), fill="black")
    for k, (text, color) in enumerate(lines):
        draw.text((pad, pad + k * (size + pad)), text, fill=color, font=font)
    return np.asarray(image)


def frame_checks(width: int, height: int, fps: int, prefix: str = "video ") -> list[tuple]:
    """refuse_bad_values' checks of a video's frame size and rate, the keys named prefix + width, height, fps."""
    return [*((v >= 16 and v % 16 == 0, f"{prefix}{k}", "a positive multiple of 16 (H.264 blocks)", v)
              for k, v in (("width", width), ("height", height))),
            (fps >= 1, f"{prefix}fps", ">= 1", fps)]


def record_episodes(env: AdroitEnv, actor, out_dir: Path, width: int = 640, height: int = 480,
                    camera: str = "vil_camera", fps: int = 100, shadows: bool = True,
                    stochastic: bool = False) -> list[dict]:
    """Film the first episode of each of env's simulations to out_dir/video_<k>.mp4.

    Returns one dict per video: path, success (the episode's success flag at its
    end) and length (steps).
    """
    refuse_bad_values(frame_checks(width, height, fps))
    td = env.reset()
    n, horizon = env.num_envs, env.horizon
    models = [env.sim_model_data(i)[0] for i in range(n)]  # after the reset: each simulation's object
    cameras = [models[0].camera(k).name for k in range(models[0].ncam)]
    if camera and camera not in cameras:
        raise ValueError(f"task {env.task_name} has no camera {camera!r}; its cameras: {', '.join(cameras)} "
                         "('' for the free camera)")
    _check_backend()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"video_{i}.mp4" for i in range(n)]
    renderers, writers = [], []
    success, length, live = np.zeros(n, bool), np.zeros(n, int), np.ones(n, bool)

    def shoot(i: int, step: int) -> None:
        """Simulation i's frame, captioned, straight into its video: no episode is held in memory."""
        renderer = renderers[i]
        renderer.update_scene(env.sim_model_data(i, models[i])[1], camera=camera if camera else -1)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        writers[i].append_data(caption(renderer.render(), step, horizon, bool(success[i])))

    try:
        renderers += [mujoco.Renderer(m, height, width) for m in models]
        writers += [imageio.get_writer(p, fps=fps, codec="libx264", macro_block_size=16) for p in paths]
        for i in range(n):
            shoot(i, 0)
        mode = ExplorationType.RANDOM if stochastic else ExplorationType.DETERMINISTIC
        with torch.no_grad(), set_exploration_type(mode):
            for step in range(1, horizon + 1):
                td = env.step(actor(td))
                done = td["next", "done"].reshape(n).numpy()
                flags = td["next", "success"].reshape(n).numpy()
                for i in np.flatnonzero(live):
                    success[i], length[i] = flags[i], step
                    shoot(i, step)
                live &= ~done
                if not live.any():
                    break
                td = step_mdp(td)
    finally:
        for renderer in renderers:
            renderer.close()
        for writer in writers:
            writer.close()
    return [{"path": p, "success": bool(s), "length": int(k)} for p, s, k in zip(paths, success, length)]
