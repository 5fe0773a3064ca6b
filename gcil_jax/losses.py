"""DDPG critic and actor (+ behaviour cloning, + Q-filter) losses.

All losses take already-normalised inputs via ``norm`` and pure ``apply`` functions, so
they are plain functions of parameters and batches (easy to test on a fixed batch).
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from gcil_jax.buffer import Transition
from gcil_jax.networks import Normalizer

ApplyActor = Callable[..., jax.Array]
ApplyCritic = Callable[..., jax.Array]


class Nets(NamedTuple):
    actor: ApplyActor  # (params, obs_n, goal_n) -> action
    critic: ApplyCritic  # (params, obs_n, goal_n, action) -> q, [...]
    norm_clip: float


def td_target(target_actor, target_critic, nets: Nets, norm: Normalizer, batch: Transition,
              reward: jax.Array, discount: jax.Array, clip_lo: float, clip_hi: float):
    """``clip(r + discount Q'(s', pi'(s')), clip_lo, clip_hi)`` with ``s'`` = ``batch.next_obs``;
    one step: ``discount = gamma (1 - done)``, the bootstrap cut where the transition reaches the
    goal (termination at success); n steps: :func:`n_step_return`'s."""
    o2, g = norm(batch.next_obs, batch.goal, nets.norm_clip)
    q2 = nets.critic(target_critic, o2, g, nets.actor(target_actor, o2, g))
    return jax.lax.stop_gradient(jnp.clip(reward + discount * q2, clip_lo, clip_hi))


def n_step_return(reward: jax.Array, done: jax.Array, valid: jax.Array, gamma):
    """From ``(B, n)`` rewards, successes and valid flags of consecutive transitions under one goal:
    ``R = sum_{k<m} gamma^k r_k`` over the ``m`` steps before the first success (included) or the
    episode's end, the bootstrap discount ``gamma^m`` (0 when those steps end at a success) and
    ``m - 1``, the index of the last counted step (whose next state is bootstrapped from)."""
    done = done * valid
    alive = jnp.cumprod(1.0 - done, axis=1)  # no success up to and including step k
    live = valid * jnp.concatenate([jnp.ones_like(alive[:, :1]), alive[:, :-1]], axis=1)
    k = jnp.arange(reward.shape[1], dtype=jnp.float32)
    ret = jnp.sum(live * gamma ** k * reward, axis=1)
    m = jnp.sum(live, axis=1)
    ended = jnp.sum(live * done, axis=1) > 0
    return ret, jnp.where(ended, 0.0, gamma ** m), jnp.maximum(m - 1, 0).astype(jnp.int32)


def critic_loss(critic_params, target_actor, target_critic, nets: Nets, norm: Normalizer,
                batch: Transition, reward: jax.Array, discount: jax.Array, clip_lo: float, clip_hi: float):
    """Mean squared TD error against :func:`td_target`."""
    o, g = norm(batch.obs, batch.goal, nets.norm_clip)
    q = nets.critic(critic_params, o, g, batch.action)
    y = td_target(target_actor, target_critic, nets, norm, batch, reward, discount, clip_lo, clip_hi)
    loss = jnp.mean((q - y) ** 2)
    return loss, {"critic_loss": loss, "q_mean": jnp.mean(q)}


def bc_loss(actor_params, nets: Nets, norm: Normalizer, expert: Transition,
            mask: jax.Array | None = None):
    """Goal-conditioned BC: ``E ||pi(s, g) - a||^2`` over (optionally masked) expert rows."""
    o, g = norm(expert.obs, expert.goal, nets.norm_clip)
    err = jnp.sum((nets.actor(actor_params, o, g) - expert.action) ** 2, axis=-1)
    if mask is None:
        return jnp.mean(err)
    return jnp.sum(mask * err) / jnp.maximum(mask.sum(), 1.0)


def actor_loss(actor_params, critic_params, nets: Nets, norm: Normalizer, batch: Transition,
               expert: Transition | None, beta: jax.Array, q_filter: bool, use_q: bool = True):
    """``-Q(s, pi(s, g)) + beta * BC`` (BC optionally Q-filtered)."""
    info = {}
    loss = jnp.zeros(())
    if use_q:
        o, g = norm(batch.obs, batch.goal, nets.norm_clip)
        pi = nets.actor(actor_params, o, g)
        q_pi = nets.critic(critic_params, o, g, pi)
        loss = -jnp.mean(q_pi)
        info["actor_q_loss"] = -jnp.mean(q_pi)
    if expert is not None:
        mask = None
        if q_filter:
            oe, ge = norm(expert.obs, expert.goal, nets.norm_clip)
            pe = nets.actor(actor_params, oe, ge)
            q_exp = nets.critic(critic_params, oe, ge, expert.action)
            q_pol = nets.critic(critic_params, oe, ge, pe)
            mask = jax.lax.stop_gradient((q_exp > q_pol).astype(jnp.float32))
            info["q_filter_frac"] = jnp.mean(mask)
        bc = bc_loss(actor_params, nets, norm, expert, mask)
        loss = loss + beta * bc
        info["bc_loss"] = bc
    info["actor_loss"] = loss
    return loss, info


def disc_loss(disc_params, disc_apply, agent_x: jax.Array, expert_x: jax.Array, key: jax.Array,
              gp_weight: float | jax.Array):
    """GAN cross-entropy with expert = real, plus ``gp_weight * (||grad D(x_hat)|| - 1)^2``
    on random interpolates between expert and agent inputs (WGAN-GP style); a Python 0 skips
    the penalty, a traced weight (one row's) always computes it."""
    d_agent = disc_apply(disc_params, agent_x)
    d_exp = disc_apply(disc_params, expert_x)
    ce = jnp.mean(jax.nn.softplus(-d_exp)) + jnp.mean(jax.nn.softplus(d_agent))
    info = {"disc_loss": ce, "disc_expert_acc": jnp.mean(d_exp > 0), "disc_agent_acc": jnp.mean(d_agent < 0)}
    loss = ce
    if isinstance(gp_weight, jax.Array) or gp_weight > 0:
        gp = gradient_penalty(disc_params, disc_apply, agent_x, expert_x, key)
        loss = loss + gp_weight * gp
        info["disc_gp"] = gp
    return loss, info


def gradient_penalty(disc_params, disc_apply, agent_x, expert_x, key):
    """``E (||grad_x D(x_hat)|| - 1)^2`` at ``x_hat = u * expert + (1 - u) * agent``."""
    n = min(agent_x.shape[0], expert_x.shape[0])
    u = jax.random.uniform(key, (n, 1))
    x_hat = u * expert_x[:n] + (1.0 - u) * agent_x[:n]
    grads = jax.vmap(jax.grad(lambda x: disc_apply(disc_params, x)))(x_hat)
    norm = jnp.sqrt(jnp.sum(grads**2, axis=-1) + 1e-12)
    return jnp.mean((norm - 1.0) ** 2)


def gail_reward(disc_params, disc_apply, x: jax.Array) -> jax.Array:
    """``log(sigmoid(D(x)) + 1e-8)``: high where the transition looks like the expert's."""
    return jnp.log(jax.nn.sigmoid(disc_apply(disc_params, x)) + 1e-8)
