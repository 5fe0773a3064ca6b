"""Collecting experience: the exploration policy, rollouts into the replay buffer, the normaliser."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from gcil_jax.envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.demos import collect_episodes, sampled_part
from gcil_jax.learner import Learner, act
from gcil_jax.losses import Nets
from gcil_jax.networks import Normalizer


def exploration(a, key, noise, random_eps):
    """Actions ``a`` ``[..., act_dim]`` plus Gaussian noise of std ``noise`` (clipped to
    [-1, 1]), each replaced with probability ``random_eps`` by a uniform random action."""
    k1, k2, k3 = jax.random.split(key, 3)
    a = jnp.clip(a + noise * jax.random.normal(k1, a.shape), -1.0, 1.0)
    rand = jax.random.uniform(k2, a.shape, minval=-1.0, maxval=1.0)
    return jnp.where((jax.random.uniform(k3, a.shape[:-1]) < random_eps)[..., None], rand, a)


def explore(cfg: Config, nets: Nets, learner: Learner, obs, goal, key):
    """The policy plus Gaussian noise ``noise_eps``, or with probability ``random_eps`` a uniform
    action; the first ``greedy_envs`` envs (of ``obs``' leading axis) get the policy's own action."""
    a = act(nets, learner, obs, goal)
    noisy = exploration(a, key, cfg.noise_eps, cfg.random_eps)
    if cfg.greedy_envs == 0:
        return noisy
    return jnp.where((jnp.arange(a.shape[0]) < cfg.greedy_envs)[:, None], a, noisy)


def fold_episodes(norm: Normalizer, eps: rb.Episodes, desired_goals: bool) -> Normalizer:
    """Fold new episodes into the running statistics.  Observations: every stored state
    (``obs[0..L]``).  Goals: every achieved goal and the episode's goal, or with
    ``desired_goals`` only the episode's goal, weighted by its ``L`` stored transitions
    (the authors' GAIL/goalGAIL normaliser, fed goals sampled without hindsight)."""
    T = eps.actions.shape[1]
    valid = jnp.arange(T + 1)[None, :] <= eps.length[:, None]
    if desired_goals:
        goal = norm.goal.update(eps.goal, eps.length.astype(jnp.float32))
    else:
        goal = norm.goal.update(jnp.concatenate([eps.ag, eps.goal[:, None]], 1),
                                jnp.concatenate([valid, valid[:, :1]], 1))
    return norm.replace(obs=norm.obs.update(eps.obs, valid), goal=goal)


def rollout(cfg: Config, env: GoalEnv, nets: Nets, learner: Learner, key) -> tuple[Learner, dict]:
    """``n_envs`` exploring episodes, stored (their sampled part) and folded into the normaliser."""
    eps, succ = collect_episodes(env, lambda o, g, k: explore(cfg, nets, learner, o, g, k), key, cfg.n_envs)
    eps = sampled_part(eps, cfg.full_episodes, cfg.sample_window)
    learner = learner.replace(buffer=rb.add(learner.buffer, eps),
                              norm=fold_episodes(learner.norm, eps, cfg.goal_norm_desired),
                              env_steps=learner.env_steps + cfg.n_envs * env.horizon,
                              rollouts=learner.rollouts + cfg.n_envs)
    return learner, {"train_success": jnp.mean(succ.astype(jnp.float32))}
