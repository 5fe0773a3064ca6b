"""Gymnasium goal-env view of every gcil-jax task, for other libraries (e.g. SB3's HER).

    import gymnasium as gym
    import gcil_jax                                   # registers the ids below
    env = gym.make("gcil_jax/FourRooms-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)     # {"observation", "achieved_goal", "desired_goal"}
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())
    frame = env.render()              # uint8 [320, 320, 3]

Ids (registered by ``import gcil_jax`` where gymnasium is installed):
``gcil_jax/FourRooms-v0``, ``gcil_jax/BlockPusher-v0``, ``gcil_jax/FetchPickAndPlace-v0``,
``gcil_jax/FetchStackTwo-v0``; keyword arguments of ``gym.make`` go to the task's
constructor (e.g. ``walls="refuse"``, ``dynamics="light"``, ``physics="mjx"``).
``make(name)`` here builds the same env from a gcil-jax task name.

The dynamics are the task's own jitted ``step`` (for MuJoCo tasks, the C backend by
default on a CPU), so a policy sees exactly what the gcil-jax trainer sees.  Reward is
the sparse ``1[success]`` of the trainer (``compute_reward``, ``compute_terminated`` and
``compute_truncated`` are vectorised over leading axes, as HER replay buffers need); an
episode terminates at success, like the trainer's training episodes, and is truncated at
the task horizon.  The observation space is the task's box (``bounds()``: finite where the
task has walls or reach limits).
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("envs.gym_adapter needs gymnasium: pip install 'gcil-jax[gym]'") from e

from gcil_jax.envs import make as make_task


class GoalEnvAdapter(gym.Env):
    """One environment of a gcil-jax task behind the Gymnasium API (goal-env dict obs)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task="four_rooms", render_mode: str | None = None, width: int = 320, height: int = 320,
                 version: int | None = None, **options):
        task = make_task(task, **options) if isinstance(task, str) else task
        if version is not None and version != task.version:  # e.g. a Minari dataset's recorded task version
            raise ValueError(f"{task.name} version {version} was asked for; these options give version {task.version}"
                             f"{getattr(task, 'VERSION_NOTE', '')}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: this env renders rgb_array frames only")
        self.task, self.render_mode, self._size = task, render_mode, (int(width), int(height))
        self._renderer = None
        b = task.bounds()
        box = lambda lo, hi: spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)  # noqa: E731
        self.observation_space = spaces.Dict({"observation": box(*b["obs"]), "achieved_goal": box(*b["goal"]),
                                              "desired_goal": box(*b["goal"])})
        self.action_space = spaces.Box(-1.0, 1.0, (task.act_dim,), np.float32)
        self._reset_to = jax.jit(task.reset_to)
        self._sample_goal = jax.jit(task.sample_goal)
        self._success = jax.jit(task.is_success)

        def step_view(state, action):  # one dispatch per step: new state and what the caller sees
            state = task.step(state, jnp.clip(action, -1.0, 1.0))
            ag = task.achieved_goal(state.obs)
            return state, (state.obs, ag, state.goal, task.is_success(ag, state.goal), state.t)

        self._step_view = jax.jit(step_view)
        self._view = jax.jit(lambda s: (s.obs, task.achieved_goal(s.obs), s.goal))
        self._state = None
        self._path: list[np.ndarray] = []

    def _obs(self, view=None) -> dict[str, np.ndarray]:
        o, ag, g = jax.device_get(view if view is not None else self._view(self._state))
        return {"observation": np.asarray(o, np.float32), "achieved_goal": np.asarray(ag, np.float32),
                "desired_goal": np.asarray(g, np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        goal = (options or {}).get("goal")
        goal = self._sample_goal(key) if goal is None else jnp.asarray(goal, jnp.float32)
        self._state = self._reset_to(key, goal)
        obs = self._obs()
        self._path = [obs["observation"]] if self.render_mode else []
        return obs, {"is_success": bool(self._state.success)}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state, view = self._step_view(self._state, np.asarray(action, np.float32))
        o, ag, g, success, t = jax.device_get(view)
        obs = self._obs((o, ag, g))
        if self.render_mode:  # the path drawn behind the agent
            self._path.append(obs["observation"])
        success = bool(success)
        truncated = int(t) >= self.task.horizon and not success
        return obs, float(success), success, truncated, {"is_success": success}

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """``1[success]`` for any leading shape (HER relabeling calls this in batches)."""
        return np.asarray(self._success(jnp.asarray(achieved_goal), jnp.asarray(desired_goal)), np.float32)

    def compute_terminated(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Success ends an episode (any leading shape)."""
        return np.asarray(self._success(jnp.asarray(achieved_goal), jnp.asarray(desired_goal)), bool)

    def compute_truncated(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Never from the goals (truncation is the horizon's, reported by ``step``)."""
        return np.zeros(np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1]), bool)

    def render(self):
        """The current state as an ``rgb_array`` frame (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from gcil_jax.envs.render import FrameRenderer

            self._renderer = FrameRenderer(self.task, *self._size)
        return self._renderer(jax.device_get(self._state), path=self._path[:-1])

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


def make(name: str, render_mode: str | None = None, **options) -> GoalEnvAdapter:
    """The gcil-jax task ``name`` (``options`` go to its constructor) as a Gymnasium env."""
    return GoalEnvAdapter(make_task(name, **options), render_mode=render_mode)
