"""The learner state, its networks and optimisers, and the run's budget arithmetic."""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from gcil_jax.envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.losses import Nets
from gcil_jax.networks import Actor, Critic, Discriminator, Normalizer, disc_features


@struct.dataclass
class Learner:
    """Everything a run needs to continue; the leading axis of every leaf is the seed."""
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    disc: Any
    disc_opt: Any
    norm: Normalizer
    buffer: rb.EpisodeBuffer
    expert: rb.EpisodeBuffer
    key: jax.Array
    env_steps: jax.Array
    updates: jax.Array
    rollouts: jax.Array


def achieved_index(env: GoalEnv) -> tuple[int, ...]:
    """The observation indices ``env.achieved_goal`` reads (every task's achieved goal is a
    selection of observation entries); a ValueError where it is not one."""
    od = env.obs_dim
    x = np.random.default_rng(0).normal(size=(3, od)).astype(np.float32)
    with jax.ensure_compile_time_eval():  # concrete values, also where called under a trace
        idx = np.asarray(env.achieved_goal(jnp.arange(od, dtype=jnp.float32)))
        ag = np.asarray(env.achieved_goal(jnp.asarray(x)))
    if idx.shape != (env.goal_dim,) or np.any(idx != np.round(idx)) or not np.allclose(ag, x[:, idx.astype(int)]):
        raise ValueError(f"{type(env).__name__}'s achieved goal is not a selection of observation entries: "
                         "--goal-input relative needs one")
    return tuple(int(i) for i in idx)


def make_normalizer(cfg: Config, env: GoalEnv) -> Normalizer:
    """A fresh normaliser for ``cfg``'s goal input (see :class:`Normalizer`)."""
    rel = achieved_index(env) if cfg.goal_input == "relative" else ()
    return Normalizer.create(env.obs_dim, env.goal_dim, rel)


# ---------------------------------------------------------------- budget
def buffer_capacity(cfg: Config, env: GoalEnv) -> int:
    cap = cfg.buffer_episodes or max(1, 1_000_000 // env.horizon)
    return max(cap, cfg.n_envs)


def steps_per_iter(cfg: Config, env: GoalEnv) -> int:
    """Env steps per iteration (gradient updates for methods without an environment)."""
    cycles = cfg.cycles_per_chunk * cfg.chunks_per_iter
    return cycles * (cfg.n_envs * env.horizon if cfg.uses_env else cfg.updates_per_cycle)


def n_iters(cfg: Config, env: GoalEnv) -> int:
    """Iterations of the whole run: ``total_steps`` rounded up to whole iterations."""
    return max(1, -(-cfg.total_steps // steps_per_iter(cfg, env)))


def total_updates(cfg: Config, env: GoalEnv) -> int:
    """Policy updates over the whole run (whole iterations, as the driver runs them)."""
    return n_iters(cfg, env) * cfg.cycles_per_chunk * cfg.chunks_per_iter * cfg.updates_per_cycle


def lr_schedule(cfg: Config, env: GoalEnv, lr: float, disc: bool = False):
    """Constant ``lr``, or a linear decay to ``lr * lr_final`` over the run's policy updates
    (``disc``: the discriminator's, over its own updates, where ``disc_lr_decay`` is on)."""
    if cfg.lr_decay == "none" or (disc and not cfg.disc_lr_decay):
        return lr
    per_cycle = cfg.disc_updates_per_cycle if disc else cfg.updates_per_cycle
    n = n_iters(cfg, env) * cfg.cycles_per_chunk * cfg.chunks_per_iter * per_cycle
    return optax.linear_schedule(lr, lr * cfg.lr_final, max(n, 1))


def annealed(value, factor, rollouts: jax.Array, every: int, start: int = 0) -> jax.Array:
    """``value`` times ``factor`` per ``every`` rollouts after the first ``start`` (the BC
    weight's and delta's annealing)."""
    return value * factor ** (jnp.maximum(rollouts - start, 0) // every).astype(jnp.float32)


# ---------------------------------------------------------------- networks and optimisers
def critic_kw(cfg: Config) -> dict[str, Any]:
    """The module fields actor and critic share for ``cfg``: sizes, init and input features."""
    return dict(hidden=cfg.hidden, weight_init=cfg.net_init, fourier=cfg.fourier, period=2 * cfg.norm_clip)


def actor_kw(cfg: Config, act_dim: int) -> dict[str, Any]:
    """The actor's module fields for ``cfg`` (training and every policy loader build it alike)."""
    return dict(critic_kw(cfg), act_dim=act_dim)


class Model(NamedTuple):
    actor: Actor
    critic: Critic
    disc: Discriminator
    nets: Nets  # pure apply functions of actor and critic
    disc_apply: Callable  # (params, features) -> logit
    actor_tx: optax.GradientTransformation
    critic_tx: optax.GradientTransformation
    disc_tx: optax.GradientTransformation


def make_model(cfg: Config, env: GoalEnv) -> Model:
    actor = Actor(**actor_kw(cfg, env.act_dim))
    critic = Critic(**critic_kw(cfg))
    disc = Discriminator(hidden=cfg.disc_hidden, weight_init=cfg.disc_init)
    nets = Nets(actor=lambda p, o, g: actor.apply({"params": p}, o, g),
                critic=lambda p, o, g, a: critic.apply({"params": p}, o, g, a), norm_clip=cfg.norm_clip)
    return Model(actor, critic, disc, nets, lambda p, x: disc.apply({"params": p}, x), *optimisers(cfg, env))


def optimisers(cfg: Config, env: GoalEnv) -> tuple[optax.GradientTransformation, ...]:
    """Adam for actor, critic and discriminator at ``cfg``'s learning rates (Python numbers, or
    one row's traced values: the optimiser states do not depend on them)."""
    return (optax.adam(lr_schedule(cfg, env, cfg.actor_lr)), optax.adam(lr_schedule(cfg, env, cfg.critic_lr)),
            optax.adam(lr_schedule(cfg, env, cfg.disc_lr, disc=True)))


def with_rates(m: Model, cfg: Config, env: GoalEnv) -> Model:
    """``m`` with the optimisers of ``cfg``'s (per-row) learning rates."""
    actor_tx, critic_tx, disc_tx = optimisers(cfg, env)
    return m._replace(actor_tx=actor_tx, critic_tx=critic_tx, disc_tx=disc_tx)


def act(nets: Nets, learner: Learner, obs, goal):
    """The deterministic policy on raw observations and goals."""
    o, g = learner.norm(obs, goal, nets.norm_clip)
    return nets.actor(learner.actor, o, g)


def make_init(cfg: Config, env: GoalEnv, m: Model, demos: "rb.Episodes | Callable | None"
              ) -> Callable[[jax.Array], Learner]:
    """``init(seed, h) -> Learner`` for one row (``h``: its per-row values); ``demos`` are the
    demonstrations, or a jittable ``(seed, h) -> demos`` where each row draws its own."""
    od, gd, ad, T = env.obs_dim, env.goal_dim, env.act_dim, env.horizon
    capacity = buffer_capacity(cfg, env) if cfg.uses_env else 1

    def init(seed, h):
        key = jax.random.PRNGKey(seed)
        key, ka, kc = jax.random.split(key, 3)
        o, g, a = jnp.zeros((1, od)), jnp.zeros((1, gd)), jnp.zeros((1, ad))
        norm = make_normalizer(cfg, env)
        gn = jnp.zeros((1, norm.goal_width))  # the normalised goal actor and critic see
        key, kd = jax.random.split(key)
        actor = m.actor.init(ka, o, gn)["params"]
        critic = m.critic.init(kc, o, gn, a)["params"]
        disc = m.disc.init(kd, disc_features(cfg.disc_input, o, a, o, g))["params"]
        copy = lambda t: jax.tree.map(lambda x: x + 0.0, t)  # noqa: E731  (own buffers: donation-safe)
        ex = demos(seed, h) if callable(demos) else demos
        expert = rb.from_episodes(ex) if ex is not None else rb.init(1, T, od, gd, ad)
        if cfg.method.normalise_from_demos:  # no environment data: normalise with the demonstrations
            valid = jnp.arange(T + 1)[None, :] <= expert.length[:, None]
            norm = norm.replace(obs=norm.obs.update(expert.obs, valid), goal=norm.goal.update(expert.ag, valid))
        return Learner(
            actor=actor, critic=critic, target_actor=copy(actor), target_critic=copy(critic),
            actor_opt=m.actor_tx.init(actor), critic_opt=m.critic_tx.init(critic),
            disc=disc, disc_opt=m.disc_tx.init(disc), norm=norm, buffer=rb.init(capacity, T, od, gd, ad),
            expert=expert, key=key, env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
            rollouts=jnp.zeros((), jnp.int32))

    return init
