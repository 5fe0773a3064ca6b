"""Brax view of every gcil-jax task, so Brax's training agents (PPO, SAC, ...) run on them.

    from brax.training.agents.ppo import train as ppo
    from gcil_jax.envs.brax_adapter import make, wrap_for_training
    env = make("four_rooms")                       # a ``brax.envs.base.Env``
    make_policy, params, metrics = ppo.train(env, num_timesteps=..., num_envs=64,
                                             episode_length=env.task.horizon,
                                             wrap_env_fn=wrap_for_training)

The observation is ``concat(obs, goal)`` (``observation_size = obs_dim + goal_dim``), the
reward the trainer's sparse ``1[success]`` and the dynamics the task's own pure ``step``
(for MuJoCo tasks, the C backend by default on a CPU), so a Brax agent sees exactly what
the gcil-jax trainer sees.  An episode ends at success (``terminate_on_success``, as in
the trainer's training episodes) or after ``episode_length`` steps; ``metrics["success"]``
is 1 on a step at the goal, so with termination (the default) Brax's
``eval/episode_success`` is the share of evaluation episodes that reached their goal
(without it, the number of steps spent there).  Success is the task's training test
(``is_success``): on Block Pusher the whole 4-D goal, stricter than the block-only test
behind gcil-jax's ``coverage``.

Pass :func:`wrap_for_training` as ``wrap_env_fn``.  Brax's default ``AutoResetWrapper``
restarts every environment slot from the state it was first reset to, which for a goal
task means the same goal in that slot for the whole run; :class:`FreshGoalAutoReset`
draws a new start and goal at every reset instead.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

from gcil_jax.envs import make as make_task


class BraxGoalEnv(Env):
    """One environment of a gcil-jax task behind ``brax.envs.base.Env``."""

    def __init__(self, task, terminate_on_success: bool = True):
        self.task = task
        self.terminate_on_success = terminate_on_success

    @property
    def observation_size(self) -> int:
        return self.task.obs_dim + self.task.goal_dim

    @property
    def action_size(self) -> int:
        return self.task.act_dim

    @property
    def backend(self) -> str:
        return "gcil-jax"

    def _obs(self, s) -> jax.Array:
        return jnp.concatenate([s.obs, s.goal], -1)

    def reset(self, rng: jax.Array) -> State:
        s = self.task.reset(rng)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=s, obs=self._obs(s), reward=zero, done=zero, metrics={"success": zero})

    def step(self, state: State, action: jax.Array) -> State:
        s = self.task.step(state.pipeline_state, jnp.clip(action, -1.0, 1.0))
        success = self.task.is_success(self.task.achieved_goal(s.obs), s.goal).astype(jnp.float32)
        done = success if self.terminate_on_success else jnp.zeros_like(success)
        return state.replace(pipeline_state=s, obs=self._obs(s), reward=success, done=done,
                             metrics={**state.metrics, "success": success})


def _split(rng: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Split a batch of raw keys (``[..., 2]``) into two batches of the same shape."""
    pairs = jax.vmap(jax.random.split)(rng.reshape(-1, rng.shape[-1]))
    return pairs[:, 0].reshape(rng.shape), pairs[:, 1].reshape(rng.shape)


class FreshGoalAutoReset(Wrapper):
    """Auto-reset a batched env to a *fresh* reset (new start state and goal) when done.

    Same contract as Brax's ``AutoResetWrapper`` (the returned state of the step that ended
    an episode carries that episode's reward and ``done``, but the next episode's
    observation), except that each reset consumes a new key per environment slot."""

    def reset(self, rng: jax.Array) -> State:
        carry, sub = _split(rng)
        state = self.env.reset(sub)
        state.info["reset_rng"] = carry
        return state

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            state.info.update(steps=jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"]))
        state = self.env.step(state.replace(done=jnp.zeros_like(state.done)), action)
        carry, sub = _split(state.info["reset_rng"])
        fresh = self.env.reset(sub)
        done = state.done

        def where_done(a, b):
            d = done.reshape(done.shape + (1,) * (a.ndim - done.ndim))
            return jnp.where(d, a, b)

        state.info["reset_rng"] = carry
        return state.replace(pipeline_state=jax.tree.map(where_done, fresh.pipeline_state, state.pipeline_state),
                             obs=where_done(fresh.obs, state.obs))


def wrap_for_training(env: Env, episode_length: int | None = None, action_repeat: int = 1,
                      randomization_fn=None) -> Wrapper:
    """Brax's training wrapper stack (vmap, episode length, auto-reset) with fresh-goal
    resets; the signature of ``brax.envs.training.wrap`` so it fits ``wrap_env_fn``.
    ``episode_length`` defaults to the task's horizon."""
    if randomization_fn is not None:
        raise ValueError("gcil-jax tasks have no Brax System to randomise; pass randomization_fn=None")
    if episode_length is None:
        episode_length = getattr(getattr(env, "task", None), "horizon", None)
        if episode_length is None:
            raise ValueError("episode_length is required for an env without a gcil-jax task")
    return FreshGoalAutoReset(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))


def make(name: str, terminate_on_success: bool = True, **options) -> BraxGoalEnv:
    """The registered task ``name`` (``options`` go to its constructor) as a Brax env."""
    return BraxGoalEnv(make_task(name, **options), terminate_on_success=terminate_on_success)
