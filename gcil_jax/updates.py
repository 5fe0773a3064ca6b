"""Gradient steps: the actor-critic update (+ BC), the discriminator update, the target networks."""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.learner import Learner, Model, annealed
from gcil_jax.losses import actor_loss, critic_loss, disc_loss, n_step_return
from gcil_jax.networks import disc_features
from gcil_jax.rewards import Reward


class Updates(NamedTuple):
    update: Callable  # (learner, key) -> (learner, info): one actor(-critic) step
    disc_update: Callable  # (learner, key) -> (learner, info): one discriminator step
    polyak: Callable  # learner -> learner with averaged target networks
    critic_batch: Callable  # (learner, key) -> (batch, following steps or None, reward, discount, fitted batch)


def make_updates(cfg: Config, m: Model, reward: Reward, gamma: float, gp_on: bool | None = None) -> Updates:
    """The update steps of ``cfg`` (its per-row numbers may be one row's traced values);
    ``gp_on``: whether the discriminator's gradient penalty is computed (default: weight > 0)."""
    nets = m.nets
    gp_weight = cfg.gp_weight if (cfg.gp_weight > 0 if gp_on is None else gp_on) else 0.0
    expert_p = cfg.expert_relabel_p if cfg.expert_relabel else 0.0
    agent_p = cfg.relabel_p if cfg.method.agent_hindsight else 0.0
    disc_agent_p = agent_p if cfg.disc_relabel_p is None else cfg.disc_relabel_p
    expert_replay, use_env, n_step = cfg.expert_replay_on, cfg.uses_env, cfg.n_step
    cat = lambda x, y: jax.tree.map(lambda a, b: jnp.concatenate([a, b]), x, y)  # noqa: E731

    def draw(buf, key, size, p, steps=True):
        """A batch of transitions and, for n-step returns (``steps``), the steps that follow each."""
        if n_step == 1 or not steps:
            return rb.sample(buf, key, size, p), None
        steps, valid = rb.sample_steps(buf, key, size, p, n_step)
        return jax.tree.map(lambda x: x[:, 0], steps), (steps, valid)

    def targets(learner, batch, following):
        """(reward, bootstrap discount, the batch with the bootstrap state as next_obs, first rewards)."""
        if following is None:
            r, done = reward.fn(learner, batch)
            return r, gamma * (1.0 - done), batch, r
        steps, valid = following
        r, done = reward.fn(learner, steps)
        ret, discount, last = n_step_return(r, done, valid, gamma)
        boot = jnp.take_along_axis(steps.next_obs, last[:, None, None], axis=1)[:, 0]
        return ret, discount, batch._replace(next_obs=boot), r[:, 0]

    def batches(learner: Learner, key):
        ka, ke = jax.random.split(key)
        batch, following = draw(learner.buffer, ka, cfg.batch_size, agent_p) if use_env else (None, None)
        expert, e_following = (draw(learner.expert, ke, cfg.expert_batch_size, expert_p, steps=expert_replay)
                               if cfg.uses_bc or expert_replay else (None, None))  # BC alone reads the first step
        if expert_replay:  # Algorithm 1: Q is fitted (and pi improved) on agent + expert rows
            batch, following = cat(batch, expert), None if following is None else cat(following, e_following)
        return batch, following, expert

    def critic_batch(learner: Learner, key):
        """What one update's critic is fitted on (for tests and probes)."""
        batch, following, _ = batches(learner, key)
        r, discount, fit_batch, _ = targets(learner, batch, following)
        return batch, following, r, discount, fit_batch

    def update(learner: Learner, key):
        info = {}
        batch, following, expert = batches(learner, key)
        beta = annealed(cfg.bc_beta, cfg.bc_anneal, learner.rollouts, cfg.bc_anneal_every)
        critic, critic_opt = learner.critic, learner.critic_opt
        if use_env:
            r, discount, fit_batch, r1 = targets(learner, batch, following)
            (_, cinfo), grads = jax.value_and_grad(critic_loss, has_aux=True)(
                critic, learner.target_actor, learner.target_critic, nets, learner.norm,
                fit_batch, r, discount, reward.lo, reward.hi)
            upd, critic_opt = m.critic_tx.update(grads, critic_opt, critic)
            critic = optax.apply_updates(critic, upd)
            info.update(cinfo, reward_mean=jnp.mean(r1))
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

    return Updates(update, disc_update, polyak, critic_batch)
