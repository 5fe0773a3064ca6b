"""Gradient steps: the actor-critic update (+ BC), the discriminator update, the target networks."""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.learner import Learner, Model, annealed
from gcil_jax.losses import actor_loss, critic_loss, disc_loss
from gcil_jax.networks import disc_features
from gcil_jax.rewards import Reward


class Updates(NamedTuple):
    update: Callable  # (learner, key) -> (learner, info): one actor(-critic) step
    disc_update: Callable  # (learner, key) -> (learner, info): one discriminator step
    polyak: Callable  # learner -> learner with averaged target networks


def make_updates(cfg: Config, m: Model, reward: Reward, gamma: float, gp_on: bool | None = None) -> Updates:
    """The update steps of ``cfg`` (its per-row numbers may be one row's traced values);
    ``gp_on``: whether the discriminator's gradient penalty is computed (default: weight > 0)."""
    nets = m.nets
    gp_weight = cfg.gp_weight if (cfg.gp_weight > 0 if gp_on is None else gp_on) else 0.0
    expert_p = cfg.expert_relabel_p if cfg.expert_relabel else 0.0
    agent_p = cfg.relabel_p if cfg.method.agent_hindsight else 0.0
    disc_agent_p = agent_p if cfg.disc_relabel_p is None else cfg.disc_relabel_p
    expert_replay, use_env = cfg.expert_replay_on, cfg.uses_env

    def update(learner: Learner, key):
        ka, ke = jax.random.split(key)
        info = {}
        batch = rb.sample(learner.buffer, ka, cfg.batch_size, agent_p) if use_env else None
        expert = rb.sample(learner.expert, ke, cfg.expert_batch_size, expert_p) if cfg.uses_bc or expert_replay else None
        if expert_replay:  # Algorithm 1: Q is fitted (and pi improved) on agent + expert rows
            batch = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), batch, expert)
        beta = annealed(cfg.bc_beta, cfg.bc_anneal, learner.rollouts, cfg.bc_anneal_every)
        critic, critic_opt = learner.critic, learner.critic_opt
        if use_env:
            r, done = reward.fn(learner, batch)
            (_, cinfo), grads = jax.value_and_grad(critic_loss, has_aux=True)(
                critic, learner.target_actor, learner.target_critic, nets, learner.norm,
                batch, r, done, gamma, reward.lo, reward.hi)
            upd, critic_opt = m.critic_tx.update(grads, critic_opt, critic)
            critic = optax.apply_updates(critic, upd)
            info.update(cinfo, reward_mean=jnp.mean(r))
        if cfg.uses_bc and not cfg.method.bc_annealed:
            beta = jnp.ones(())
        (_, ainfo), grads = jax.value_and_grad(actor_loss, has_aux=True)(
            learner.actor, critic, nets, learner.norm, batch, expert if cfg.uses_bc else None, beta, cfg.q_filter,
            use_q=use_env)
        upd, actor_opt = m.actor_tx.update(grads, learner.actor_opt, learner.actor)
        info.update(ainfo)
        if cfg.uses_bc:
            info["bc_beta"] = beta
        learner = learner.replace(actor=optax.apply_updates(learner.actor, upd), actor_opt=actor_opt,
                                  critic=critic, critic_opt=critic_opt, updates=learner.updates + 1)
        return learner, info

    def feats(b: rb.Transition):  # D sees raw inputs, as the authors' did
        return disc_features(cfg.disc_input, b.obs, b.action, b.next_obs, b.goal)

    def disc_update(learner: Learner, key):
        ka, ke, kg = jax.random.split(key, 3)
        agent = rb.sample(learner.buffer, ka, cfg.disc_batch_size, disc_agent_p)
        expert = rb.sample(learner.expert, ke, cfg.disc_batch_size, expert_p)
        (_, info), grads = jax.value_and_grad(disc_loss, has_aux=True)(
            learner.disc, m.disc_apply, feats(agent), feats(expert), kg, gp_weight)
        upd, disc_opt = m.disc_tx.update(grads, learner.disc_opt, learner.disc)
        return learner.replace(disc=optax.apply_updates(learner.disc, upd), disc_opt=disc_opt), info

    def polyak(learner: Learner) -> Learner:
        mix = lambda t, s: jax.tree.map(lambda a, b: cfg.polyak * a + (1 - cfg.polyak) * b, t, s)  # noqa: E731
        return learner.replace(target_actor=mix(learner.target_actor, learner.actor),
                               target_critic=mix(learner.target_critic, learner.critic))

    return Updates(update, disc_update, polyak)
