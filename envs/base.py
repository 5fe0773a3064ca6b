"""A small pure-functional protocol for goal-conditioned tasks.

Every task is an immutable object whose methods are pure ``jnp`` functions of explicit
state, so they can be ``jit``-ed, ``vmap``-ed over environments and seeds, and ``scan``-ned
over time.  The learner only ever sees this interface.
"""
from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class EnvState:
    """State of one environment: the observation, the episode's goal, the step count and
    whether the goal has been reached (latched at the first success).  ``physics`` holds
    task-specific simulator state (empty for kinematic tasks)."""

    obs: jax.Array
    goal: jax.Array
    t: jax.Array
    success: jax.Array
    physics: Any = None


class GoalEnv(Protocol):
    """What a goal-conditioned task provides (all methods pure, single environment)."""

    name: str
    version: int
    obs_dim: int
    goal_dim: int
    act_dim: int
    horizon: int
    gamma: float

    def reset(self, key: jax.Array) -> EnvState:
        """Start an episode with a fresh goal drawn from :meth:`sample_goal`."""

    def reset_to(self, key: jax.Array, goal: jax.Array) -> EnvState:
        """Start an episode towards a given goal (evaluation)."""

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        """Advance one step; ``action`` in ``[-1, 1]^act_dim``."""

    def achieved_goal(self, obs: jax.Array) -> jax.Array:
        """Map observations (``[..., obs_dim]``) to goal space (``[..., goal_dim]``)."""

    def is_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        """Training success test, broadcasting over leading axes."""

    def sample_goal(self, key: jax.Array) -> jax.Array:
        """A goal uniform over the feasible goal space."""

    def eval_goals(self) -> jax.Array:
        """The fixed evaluation goal set ``[n_eval, goal_dim]``."""

    def bounds(self) -> dict[str, tuple[Any, Any]]:
        """Per-dimension ``(low, high)`` NumPy arrays of the ``"obs"`` and ``"goal"`` a run of
        this task can produce (from its geometry; demo files are checked against them)."""

    def expert_action(self, obs: jax.Array, goal: jax.Array) -> jax.Array:
        """The scripted expert's action."""


def auto_reset_step(env: GoalEnv, state: EnvState, action: jax.Array, key: jax.Array) -> EnvState:
    """Step, and when the episode has run its horizon start a new one with a *fresh* goal.

    A fresh key is consumed per reset, so goal diversity never collapses to one goal per
    environment slot.
    """
    nxt = env.step(state, action)
    fresh = env.reset(key)
    done = nxt.t >= env.horizon
    return jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, nxt)
