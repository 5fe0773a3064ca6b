"""Gymnasium goal-env view of every gcil-jax task, for other libraries (e.g. SB3's HER).

    from gcil_jax.envs.gym_adapter import make
    env = make("four_rooms")          # or "block_pusher", ...
    obs, info = env.reset(seed=0)     # {"observation", "achieved_goal", "desired_goal"}
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())

The dynamics are the task's own jitted ``step`` (for MuJoCo tasks, the C backend by
default on a CPU), so a policy sees exactly what the gcil-jax trainer sees.  Reward is
the sparse ``1[success]`` of the trainer (``compute_reward`` is vectorised over leading
axes, as HER replay buffers need); an episode terminates at success, like the trainer's
training episodes, and is truncated at the task horizon.  Requires ``gymnasium``
(``pip install 'gcil-jax[gym]'``).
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

    metadata = {"render_modes": []}

    def __init__(self, task):
        self.task = task
        inf = np.float32(np.inf)
        box = lambda n: spaces.Box(-inf, inf, (n,), np.float32)
        self.observation_space = spaces.Dict({"observation": box(task.obs_dim), "achieved_goal": box(task.goal_dim),
                                              "desired_goal": box(task.goal_dim)})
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
        return self._obs(), {"is_success": bool(self._state.success)}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state, view = self._step_view(self._state, np.asarray(action, np.float32))
        o, ag, g, success, t = jax.device_get(view)
        obs = self._obs((o, ag, g))
        success = bool(success)
        truncated = int(t) >= self.task.horizon and not success
        return obs, float(success), success, truncated, {"is_success": success}

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """``1[success]`` for any leading shape (HER relabeling calls this in batches)."""
        return np.asarray(self._success(jnp.asarray(achieved_goal), jnp.asarray(desired_goal)), np.float32)


def make(name: str, **options) -> GoalEnvAdapter:
    """The registered task ``name`` (``options`` go to its constructor) as a Gymnasium env."""
    return GoalEnvAdapter(make_task(name, **options))
