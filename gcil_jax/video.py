"""Videos of a trained policy: roll it out on its task and write the frames (``gcil-jax render``).

Each episode starts from the task's start state with a goal (given, or drawn from the
evaluation goals), runs the deterministic policy until the goal is reached or the horizon
ends, and holds its last frame for half a second.  ``.gif`` files are written with Pillow,
``.mp4`` with imageio's ffmpeg (``pip install 'gcil-jax[video]'``).
"""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

FORMATS = (".gif", ".mp4")


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    d.rectangle((0, 0, img.width, 14), fill=(0, 0, 0))
    d.text((3, 1), text, fill=(255, 255, 255))
    return np.asarray(img)


def rollout_frames(policy, goals: np.ndarray, width: int = 320, height: int = 320, seed: int = 0,
                   hold: int = 12, max_steps: int | None = None, task=None) -> tuple[list[np.ndarray], list[dict]]:
    """Frames of one episode per goal in ``goals`` [n, goal_dim] and a summary per episode
    (steps, success); ``task``: the policy's task, if already built."""
    from gcil_jax.config import make_env
    from gcil_jax.envs.render import FrameRenderer

    task = make_env(policy.cfg) if task is None else task
    reset_to, step = jax.jit(task.reset_to), jax.jit(task.step)
    act = jax.jit(policy.apply)
    renderer = FrameRenderer(task, width, height)
    frames, episodes = [], []
    horizon = task.horizon if max_steps is None else min(task.horizon, max_steps)
    try:
        for i, goal in enumerate(np.asarray(goals, np.float32)):
            state = reset_to(jax.random.PRNGKey(seed + i), jnp.asarray(goal))
            path, t = [], 0
            while True:
                success = bool(state.success)
                frames.append(_caption(renderer(jax.device_get(state), path=path),
                                       f"episode {i + 1}/{len(goals)}  step {t}" + ("  reached" if success else "")))
                if success or t >= horizon:
                    break
                path.append(np.asarray(state.obs))
                state = step(state, act(state.obs, state.goal))
                t += 1
            frames += [frames[-1]] * hold
            episodes.append({"goal": goal.tolist(), "steps": t, "success": success})
    finally:
        renderer.close()
    return frames, episodes


def write_video(path: str, frames: list[np.ndarray], fps: int = 25) -> None:
    """``frames`` to ``path`` (.gif or .mp4), written whole or not at all."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise ValueError(f"{path!r}: give a .gif or .mp4 file name")
    if not frames:
        raise ValueError("no frames to write")
    tmp = f"{path}.tmp{ext}"
    if ext == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(tmp, save_all=True, append_images=imgs[1:], duration=max(1, round(1000 / fps)), loop=0)
    else:
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary)
        except ImportError:
            raise ValueError("writing .mp4 needs imageio and imageio-ffmpeg: pip install 'gcil-jax[video]' "
                             "(or write a .gif)") from None
        import warnings

        with warnings.catch_warnings():  # ffmpeg runs as a subprocess: jax's warning about fork does not apply to it
            warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
            with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=16) as w:
                for f in frames:
                    w.append_data(f)
    os.replace(tmp, path)
