"""The reward the critic learns from, and the clip on its targets, in one place."""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax.envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.learner import annealed
from gcil_jax.losses import gail_reward
from gcil_jax.networks import disc_features


LOG_EPS = float(np.log(np.float32(1e-8)))  # the log-D reward's floor, log(1e-8) in float32


class Reward(NamedTuple):
    fn: Callable  # (learner, batch) -> (reward, success), both [B]
    lo: float  # critic targets are clipped to [lo, hi]
    hi: float


def make_reward(cfg: Config, env: GoalEnv, disc_apply: Callable, gamma: float) -> Reward:
    """The whole reward formula for ``cfg``, at sampling time, for the batch's (relabeled) goals:

        r = w_task * 1[success] + delta * log(sigmoid(D(x)) + 1e-8)   (with a discriminator)
        r = 1[success]                                                   (without)

    with ``w_task`` by ``reward_mix``: paper 1 - delta (Algorithm 1), original 0 (log D only),
    capped 1; ``delta`` is annealed by ``delta_anneal`` per ``delta_anneal_every`` of the
    learner's rollouts after its first ``delta_anneal_from`` (Algorithm 1), constant at the
    default factor 1.
    ``success`` is the task's test (``train_success="threshold"``) or an exact match
    ``g == next achieved goal`` (``"exact"``); episodes terminate there.  Critic targets are
    clipped below at ``delta * log(1e-8) / (1 - gamma)`` and above at ``w_task`` (``paper`` with
    delta annealed: at 1, the largest ``w_task``; ``capped``: at 0, so a success's target is 0
    whatever D says); without a discriminator to [0, 1].
    D sees raw (unnormalised) inputs, as the authors' did."""
    def w_task(delta):
        return {"paper": 1.0 - delta, "original": 0.0, "capped": 1.0}[cfg.reward_mix] if cfg.uses_disc else 1.0

    if cfg.uses_disc:  # bounds that hold for every annealed delta (it only shrinks; paper's w_task grows to 1)
        lo = cfg.delta * LOG_EPS / (1.0 - gamma)
        hi = 0.0 if cfg.reward_mix == "capped" else w_task(cfg.delta * (cfg.delta_anneal >= 1.0))
    else:
        lo, hi = 0.0, 1.0

    def fn(learner, batch: rb.Transition):
        delta = annealed(cfg.delta, cfg.delta_anneal, learner.rollouts, cfg.delta_anneal_every, cfg.delta_anneal_from)
        if cfg.train_success == "exact":
            success = jnp.all(jnp.abs(batch.next_ag - batch.goal) < 1e-6, axis=-1).astype(jnp.float32)
        elif cfg.train_success == "stored":
            success = stored_success(env, batch).astype(jnp.float32)
        else:
            success = env.is_success(batch.next_ag, batch.goal).astype(jnp.float32)
        reward = w_task(delta) * success
        if cfg.uses_disc:
            x = disc_features(cfg.disc_input, batch.obs, batch.action, batch.next_obs, batch.goal)
            reward = reward + delta * gail_reward(learner.disc, disc_apply, x)
        return reward, success

    return Reward(fn, lo, hi)


def stored_success(env, batch: rb.Transition) -> jax.Array:
    """The success flag the authors' episodes stored for their own goal, which their GAIL (no
    relabeling) read back instead of recomputing it: the task's test on most tasks; on Pick &
    Place gym's 50-step TimeLimit flag (set on the 50th step, success or not); none on Stack
    Two.  A relabeled sample has no stored flag."""
    kind = getattr(env, "stored_success", "task")
    if kind == "time_limit":
        flag = batch.t + 1 == env.authors_eval_steps
    elif kind == "none":
        flag = jnp.zeros(batch.goal.shape[:-1], bool)
    else:
        flag = env.is_success(batch.next_ag, batch.goal)
    return flag & ~batch.relabeled
