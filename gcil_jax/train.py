"""The fused training program: one jitted, scanned chunk, vmapped over seeds.

``make_train(cfg, env, demos)`` returns :class:`TrainFns` whose functions are pure over a
:class:`Learner` pytree that holds *everything* a run needs to continue (parameters,
targets, optimiser states, normaliser, replay and expert buffers, RNG, counters).  A chunk
is ``cycles_per_chunk`` cycles; one cycle is

    rollout n_envs episodes -> insert into the ring buffer -> update the normaliser
    -> disc_updates_per_cycle x [discriminator step]
    -> updates_per_cycle x [sample + relabel + reward, critic step, actor step] -> polyak targets

all inside one ``lax.scan``.  The learner's leading axis is the *row*: a seed, or in a
sweep a (grid point, seed) pair; each row carries its own values of the shape-free numbers
(``hyper.PER_ROW``: learning rates, delta, relabel probabilities, ...), so one program trains
a whole grid.  The parts live in their own modules: ``learner`` (state, networks, budget),
``rollout``, ``rewards``, ``updates``, ``evaluation``, ``hyper`` (per-row values) and
``sharding`` (rows over devices).
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from gcil_jax.envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax import hyper as hp
from gcil_jax.evaluation import make_evaluation
from gcil_jax.learner import Learner, act, make_init, make_model, with_rates
from gcil_jax.losses import Nets, td_target
from gcil_jax.networks import disc_features
from gcil_jax.rewards import make_reward
from gcil_jax.rollout import rollout
from gcil_jax.sharding import SeedSplit
from gcil_jax.updates import make_updates

TRACE_COUNT = {"chunk": 0}  # incremented at trace time; tests use it to catch recompiles


class TrainFns(NamedTuple):
    # seed ids (R,) int, one per row -> Learner with leading axis padded_seeds(cfg) >= R (split over
    # devices; rows past R repeat row R - 1); every other function's outputs keep the R real rows only
    init: Callable[[jax.Array], Learner]
    chunk: Callable[[Learner], tuple[Learner, dict]]  # chunk_fn(learner, hyper)
    chunk_fn: Callable  # jitted (learner, hyper) -> (learner, info); the learner is donated
    hyper: dict  # the rows' per-row values (hyper.PER_ROW -> (padded rows,) float32)
    evaluate: Callable[[Learner], jax.Array]  # -> (S,) coverage
    evaluate_goals: Callable[[Learner], jax.Array]  # -> (S, n_eval) reached?
    evaluate_metrics: Callable[[Learner], dict]  # -> {"coverage": (S,), ["goal_coverage" | "coverage_50": (S,)]}
    # single-seed functions (plots, probes, tests, the FLOP count)
    policy: Callable  # (learner, obs, goal) -> action (deterministic)
    disc_logit: Callable  # (learner, obs, action, next_obs, goal) -> D logit
    reward: Callable  # (learner, batch) -> (reward, done)
    target: Callable  # (learner, batch) -> the critic's clipped one-step TD target of batch
    demo_q: Callable  # (learner) -> the critic at the demos' transitions (dict)
    update_one: Callable  # unjitted update
    disc_update_one: Callable  # unjitted discriminator update
    critic_batch: Callable  # unjitted (learner, key) -> what one update's critic is fitted on (updates.Updates)
    nets: Nets


def make_train(cfg: Config, env: GoalEnv, demos: "rb.Episodes | Callable | None",
               rows: "list[dict[str, float]] | None" = None) -> TrainFns:
    """Build the pure init / chunk / evaluate functions for ``cfg`` (all jitted) over
    ``cfg.seeds`` rows; ``demos``: the demonstrations, or a jittable ``(seed, row values) ->
    demos`` where each row draws its own.  ``rows``: each row's per-row values
    (:func:`hyper.resolve`; default ``cfg``'s for every row)."""
    cfg.validate()
    if cfg.uses_demos and demos is None:
        raise ValueError(f"algo {cfg.algo!r} needs demonstrations")
    uniform = rows is None  # every row cfg's: init and chunk then take any number of rows
    rows = [hp.resolve(cfg, env)] * cfg.seeds if rows is None else rows
    if len(rows) != cfg.seeds:
        raise ValueError(f"{len(rows)} rows of per-row values for {cfg.seeds} rows")
    m = make_model(cfg, env)
    gamma = env.gamma if cfg.gamma is None else cfg.gamma
    reward = make_reward(cfg, env, m.disc_apply, gamma)
    gp_on = cfg.gp_weight > 0  # static (hyper.static_key): every row of the program computes it, or none
    up = make_updates(cfg, m, reward, gamma, gp_on)
    ev = make_evaluation(cfg, env, m.nets)
    seeds = SeedSplit(cfg)
    hyper = seeds.pad(hp.stack(rows))

    def row_cycle(h: dict) -> Callable:
        """One row's cycle, its losses built from that row's values ``h`` (traced)."""
        c = hp.view(cfg, h)
        rew = make_reward(c, env, m.disc_apply, c.gamma)
        u = make_updates(c, with_rates(m, c, env), rew, c.gamma, gp_on)

        def cycle(learner: Learner, _):
            key, k_roll, k_upd = jax.random.split(learner.key, 3)
            learner, info = learner.replace(key=key), {}
            if cfg.uses_env:
                learner, info = rollout(c, env, m.nets, learner, k_roll)
            if cfg.uses_disc and cfg.disc_updates_per_cycle > 0:
                k_upd, k_disc = jax.random.split(k_upd)
                learner, dinfo = jax.lax.scan(u.disc_update, learner, jax.random.split(k_disc, cfg.disc_updates_per_cycle))
                info.update(jax.tree.map(jnp.mean, dinfo))
            learner, uinfo = jax.lax.scan(u.update, learner, jax.random.split(k_upd, cfg.updates_per_cycle))
            info.update(jax.tree.map(jnp.mean, uinfo))
            if cfg.uses_env:  # once per cycle, as in the authors' code
                learner = u.polyak(learner)
            return learner, info

        return cycle

    def chunk_fn(learner, h):  # vmapped over rows; the chunk's infos keep the real rows only
        TRACE_COUNT["chunk"] += 1
        learner, info = seeds.split(jax.vmap(lambda L, hr: _scan_chunk(row_cycle(hr), L, cfg.cycles_per_chunk)))(learner, h)
        return learner, seeds.real(info)

    def fit(h, n):  # the per-row values for a learner of n rows
        if h["delta"].shape[0] == n:
            return h
        if not uniform:
            raise ValueError(f"a learner of {n} rows for a program of {h['delta'].shape[0]} rows")
        return jax.tree.map(lambda x: jnp.repeat(x[:1], n, 0), h)

    chunk_jit = jax.jit(chunk_fn, donate_argnums=0)
    init_jit = jax.jit(lambda ids, h: seeds.split(jax.vmap(make_init(cfg, env, m, demos)))(seeds.pad(ids), h))

    def target(learner, batch):
        r, done = reward.fn(learner, batch)
        return td_target(learner.target_actor, learner.target_critic, m.nets, learner.norm, batch, r,
                         gamma * (1.0 - done), reward.lo, reward.hi)

    on_seeds = lambda f: jax.jit(lambda L: seeds.real(seeds.split(f)(L)))  # noqa: E731
    return TrainFns(
        init=lambda ids: init_jit(ids, fit(hyper, seeds.pad_count(len(ids)))),
        chunk=lambda L: chunk_jit(L, fit(hyper, L.key.shape[0])), chunk_fn=chunk_jit, hyper=hyper,
        evaluate=on_seeds(ev.coverage), evaluate_goals=on_seeds(ev.goals), evaluate_metrics=on_seeds(ev.metrics),
        policy=jax.jit(lambda L, o, g: act(m.nets, L, o, g)),
        disc_logit=jax.jit(lambda L, o, a, o2, g: m.disc_apply(L.disc, disc_features(cfg.disc_input, o, a, o2, g))),
        reward=jax.jit(reward.fn),
        target=jax.jit(target), demo_q=jax.jit(ev.demo_q),
        update_one=up.update, disc_update_one=up.disc_update, critic_batch=up.critic_batch,
        nets=m.nets)


def _scan_chunk(cycle: Callable, learner: Learner, n: int):
    learner, info = jax.lax.scan(cycle, learner, None, length=n)
    return learner, jax.tree.map(jnp.mean, info)
