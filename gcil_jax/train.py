"""The fused training program: one jitted, scanned chunk, vmapped over seeds.

``make_train(cfg, env, demos)`` returns :class:`TrainFns` whose functions are pure over a
:class:`Learner` pytree that holds *everything* a run needs to continue (parameters,
targets, optimiser states, normaliser, replay and expert buffers, RNG, counters).  A chunk
is ``cycles_per_chunk`` cycles; one cycle is

    rollout n_envs episodes -> insert into the ring buffer -> update the normaliser
    -> disc_updates_per_cycle x [discriminator step]
    -> updates_per_cycle x [sample + relabel + reward, critic step, actor step] -> polyak targets

all inside one ``lax.scan``.  The parts live in their own modules: ``learner`` (state,
networks, budget), ``rollout``, ``rewards``, ``updates``, ``evaluation`` and ``sharding``
(seeds over devices).
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from gcil_jax.envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.evaluation import make_evaluation
from gcil_jax.learner import Learner, act, make_init, make_model
from gcil_jax.losses import Nets, td_target
from gcil_jax.networks import disc_features
from gcil_jax.rewards import make_reward
from gcil_jax.rollout import rollout
from gcil_jax.sharding import SeedSplit
from gcil_jax.updates import make_updates

TRACE_COUNT = {"chunk": 0}  # incremented at trace time; tests use it to catch recompiles


class TrainFns(NamedTuple):
    # seeds (S,) int -> Learner with leading axis padded_seeds(cfg) >= S (split over devices; rows
    # past S repeat seed S - 1); every other function's outputs keep the S real seeds only
    init: Callable[[jax.Array], Learner]
    chunk: Callable[[Learner], tuple[Learner, dict]]
    evaluate: Callable[[Learner], jax.Array]  # -> (S,) coverage
    evaluate_goals: Callable[[Learner], jax.Array]  # -> (S, n_eval) reached?
    evaluate_metrics: Callable[[Learner], dict]  # -> {"coverage": (S,), ["goal_coverage" | "coverage_50": (S,)]}
    # single-seed functions (plots, probes, tests, the FLOP count)
    policy: Callable  # (learner, obs, goal) -> action (deterministic)
    disc_logit: Callable  # (learner, obs, action, next_obs, goal) -> D logit
    reward: Callable  # (learner, batch) -> (reward, done)
    target: Callable  # (learner, batch) -> the critic's clipped TD target
    demo_q: Callable  # (learner) -> the critic at the demos' transitions (dict)
    update_one: Callable  # unjitted update
    disc_update_one: Callable  # unjitted discriminator update
    nets: Nets


def make_train(cfg: Config, env: GoalEnv, demos: "rb.Episodes | Callable | None") -> TrainFns:
    """Build the pure init / chunk / evaluate functions for ``cfg`` (all jitted); ``demos``: the
    demonstrations, or a jittable ``seed -> demos`` where each seed draws its own."""
    cfg.validate()
    if cfg.uses_demos and demos is None:
        raise ValueError(f"algo {cfg.algo!r} needs demonstrations")
    m = make_model(cfg, env)
    gamma = env.gamma if cfg.gamma is None else cfg.gamma
    reward = make_reward(cfg, env, m.disc_apply, gamma)
    up = make_updates(cfg, m, reward, gamma)
    ev = make_evaluation(cfg, env, m.nets)
    seeds = SeedSplit(cfg)

    def cycle(learner: Learner, _):
        key, k_roll, k_upd = jax.random.split(learner.key, 3)
        learner, info = learner.replace(key=key), {}
        if cfg.uses_env:
            learner, info = rollout(cfg, env, m.nets, learner, k_roll)
        if cfg.uses_disc and cfg.disc_updates_per_cycle > 0:
            k_upd, k_disc = jax.random.split(k_upd)
            learner, dinfo = jax.lax.scan(up.disc_update, learner, jax.random.split(k_disc, cfg.disc_updates_per_cycle))
            info.update(jax.tree.map(jnp.mean, dinfo))
        learner, uinfo = jax.lax.scan(up.update, learner, jax.random.split(k_upd, cfg.updates_per_cycle))
        info.update(jax.tree.map(jnp.mean, uinfo))
        if cfg.uses_env:  # once per cycle, as in the authors' code
            learner = up.polyak(learner)
        return learner, info

    def chunk(learner):  # vmapped over seeds; the chunk's infos keep the real seeds only
        TRACE_COUNT["chunk"] += 1
        learner, info = seeds.split(jax.vmap(lambda L: _scan_chunk(cycle, L, cfg.cycles_per_chunk)))(learner)
        return learner, seeds.real(info)

    def target(learner, batch):
        r, done = reward.fn(learner.disc, batch)
        return td_target(learner.target_actor, learner.target_critic, m.nets, learner.norm, batch, r, done, gamma,
                         reward.lo, reward.hi)

    on_seeds = lambda f: jax.jit(lambda L: seeds.real(seeds.split(f)(L)))  # noqa: E731
    return TrainFns(
        init=jax.jit(lambda ids: seeds.split(jax.vmap(make_init(cfg, env, m, demos)))(seeds.pad(ids))),
        chunk=jax.jit(chunk, donate_argnums=0),
        evaluate=on_seeds(ev.coverage), evaluate_goals=on_seeds(ev.goals), evaluate_metrics=on_seeds(ev.metrics),
        policy=jax.jit(lambda L, o, g: act(m.nets, L, o, g)),
        disc_logit=jax.jit(lambda L, o, a, o2, g: m.disc_apply(L.disc, disc_features(cfg.disc_input, o, a, o2, g))),
        reward=jax.jit(lambda L, batch: reward.fn(L.disc, batch)),
        target=jax.jit(target), demo_q=jax.jit(ev.demo_q),
        update_one=up.update, disc_update_one=up.disc_update, nets=m.nets)


def _scan_chunk(cycle: Callable, learner: Learner, n: int):
    learner, info = jax.lax.scan(cycle, learner, None, length=n)
    return learner, jax.tree.map(jnp.mean, info)
