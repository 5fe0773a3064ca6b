"""The fused training program: one jitted, scanned chunk, vmapped over seeds.

``make_train(cfg, env, demos)`` returns :class:`TrainFns` whose functions are pure over a
:class:`Learner` pytree that holds *everything* a run needs to continue (parameters,
targets, optimiser states, normaliser, replay and expert buffers, RNG, counters).  A chunk
is ``cycles_per_chunk`` cycles; one cycle is

    rollout n_envs episodes -> insert into the ring buffer -> update the normaliser
    -> updates_per_cycle x [sample + relabel, critic step, actor step] -> polyak targets

all inside one ``lax.scan``.  The leading axis of every Learner leaf is the seed.
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from envs.base import GoalEnv
from gcil_jax import buffer as rb
from gcil_jax.config import Config
from gcil_jax.demos import collect_episodes, sampled_part
from gcil_jax.losses import Nets, actor_loss, critic_loss, disc_loss, gail_reward, td_target
from gcil_jax.networks import Actor, Critic, Discriminator, Normalizer, disc_features

TRACE_COUNT = {"chunk": 0}  # incremented at trace time; tests use it to catch recompiles


@struct.dataclass
class Learner:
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


class TrainFns(NamedTuple):
    # seeds (S,) int -> Learner with leading axis padded_seeds(cfg) >= S (split over devices; rows
    # past S repeat seed S - 1); every other function's outputs keep the S real seeds only
    init: Callable[[jax.Array], Learner]
    chunk: Callable[[Learner], tuple[Learner, dict]]
    evaluate: Callable[[Learner], jax.Array]  # -> (S,) coverage
    evaluate_goals: Callable[[Learner], jax.Array]  # -> (S, n_eval) reached?
    evaluate_metrics: Callable[[Learner], dict]  # -> {"coverage": (S,), ["goal_coverage" | "coverage_50": (S,)]}
    disc_logit: Callable  # (single-seed learner, obs, action, next_obs, goal) -> D logit
    policy: Callable  # (single-seed learner, obs, goal) -> action (deterministic)
    nets: Nets
    chunk_one: Callable  # unjitted single-seed chunk (benchmarks)
    update_one: Callable  # unjitted single-seed update (benchmarks, tests)
    disc_update_one: Callable  # unjitted single-seed discriminator update (benchmarks)
    reward: Callable  # (single-seed learner, batch) -> (reward, done)
    target: Callable  # (single-seed learner, batch) -> the critic's clipped TD target
    demo_q: Callable  # (single-seed learner) -> the critic at the demos' transitions (dict)


def buffer_capacity(cfg: Config, env: GoalEnv) -> int:
    cap = cfg.buffer_episodes or max(1, 1_000_000 // env.horizon)
    return max(cap, cfg.n_envs)


def steps_per_iter(cfg: Config, env: GoalEnv) -> int:
    """Env steps per iteration (gradient updates for algo=bc)."""
    cycles = cfg.cycles_per_chunk * cfg.chunks_per_iter
    return cycles * (cfg.n_envs * env.horizon if cfg.uses_env else cfg.updates_per_cycle)


def n_iters(cfg: Config, env: GoalEnv) -> int:
    """Iterations of the whole run: ``total_steps`` rounded up to whole iterations."""
    return max(1, -(-cfg.total_steps // steps_per_iter(cfg, env)))


def total_updates(cfg: Config, env: GoalEnv) -> int:
    """Policy updates over the whole run (whole iterations, as the driver runs them)."""
    return n_iters(cfg, env) * cfg.cycles_per_chunk * cfg.chunks_per_iter * cfg.updates_per_cycle


def lr_schedule(cfg: Config, env: GoalEnv, lr: float):
    """Constant ``lr``, or a linear decay to ``lr * lr_final`` over the run's updates."""
    if cfg.lr_decay == "none":
        return lr
    return optax.linear_schedule(lr, lr * cfg.lr_final, total_updates(cfg, env))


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
    return Normalizer(obs=norm.obs.update(eps.obs, valid), goal=goal)


def seed_devices(cfg: Config) -> list:
    """The local devices ``cfg.seeds`` are split over: the fewest that give each device a share
    of ``ceil(seeds / D)`` seeds, with ``D = cfg.devices`` or, with 0, as many as this machine
    has (at most the seed count).  When the count does not divide the seeds, the last seed is
    repeated to fill the last device (see :func:`padded_seeds`)."""
    devs = jax.local_devices()
    if cfg.devices > len(devs):
        raise ValueError(f"--devices {cfg.devices}: this machine has {len(devs)} {devs[0].platform} device"
                         f"{'s' if len(devs) > 1 else ''}")
    if cfg.devices > cfg.seeds:
        raise ValueError(f"--devices {cfg.devices} is more than --seeds {cfg.seeds}")
    share = -(-cfg.seeds // (cfg.devices or min(len(devs), cfg.seeds)))
    # the fewest devices giving that share: none is left holding only repeated seeds
    # (--seeds 4 --devices 3 runs 2 + 2 on 2)
    return devs[:-(-cfg.seeds // share)]


def padded_seeds(cfg: Config) -> int:
    """The learner's seed axis: ``cfg.seeds`` rounded up to a multiple of the device count.
    Rows past ``cfg.seeds`` repeat the last seed (the same numbers, computed twice) and are
    dropped from every metric and checkpoint."""
    n = len(seed_devices(cfg))
    return -(-cfg.seeds // n) * n


def over_seeds(f: Callable, devices: list) -> Callable:
    """``f`` (vmapped over the leading seed axis of every argument and output) run with the
    seeds split evenly over ``devices``: each device runs ``f`` on its own share (its host
    callbacks too), with no communication between them."""
    if len(devices) == 1:
        return f
    mesh = Mesh(np.array(devices), ("seed",))
    spec = PartitionSpec("seed")
    # no collectives: each shard is a whole single-device program, so skip the replication checks
    # (they reject scans whose carry starts as a constant, like the rollouts' step counters)
    return jax.shard_map(f, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)


def make_train(cfg: Config, env: GoalEnv, demos: rb.Episodes | None) -> TrainFns:
    """Build the pure init / chunk / evaluate functions for ``cfg`` (all jitted)."""
    cfg.validate()
    actor_mod = Actor(hidden=cfg.hidden, act_dim=env.act_dim, weight_init=cfg.net_init)
    critic_mod = Critic(hidden=cfg.hidden, weight_init=cfg.net_init)
    nets = Nets(actor=lambda p, o, g: actor_mod.apply({"params": p}, o, g),
                critic=lambda p, o, g, a: critic_mod.apply({"params": p}, o, g, a), norm_clip=cfg.norm_clip)
    actor_tx = optax.adam(lr_schedule(cfg, env, cfg.actor_lr))
    critic_tx = optax.adam(lr_schedule(cfg, env, cfg.critic_lr))
    disc_mod = Discriminator(hidden=cfg.disc_hidden, weight_init=cfg.disc_init)
    disc_apply = lambda p, x: disc_mod.apply({"params": p}, x)
    disc_tx = optax.adam(cfg.disc_lr)
    gamma = env.gamma if cfg.gamma is None else cfg.gamma
    use_env, use_demos, use_disc = cfg.uses_env, cfg.uses_demos, cfg.uses_disc
    if use_disc:
        # r = w_task * 1[success] + delta * log D;  log D >= log(1e-8); targets <= clip_hi
        w_task = {"paper": 1.0 - cfg.delta, "original": 0.0, "capped": 1.0}[cfg.reward_mix]
        clip_lo = cfg.delta * float(jnp.log(1e-8)) / (1.0 - gamma)
        clip_hi = 0.0 if cfg.reward_mix == "capped" else w_task
    else:
        w_task = 1.0
        clip_lo, clip_hi = 0.0, w_task  # rewards are 1[success] in [0, w_task]
    if use_demos and demos is None:
        raise ValueError(f"algo {cfg.algo!r} needs demonstrations")
    expert_p = cfg.expert_relabel_p if cfg.expert_relabel else 0.0
    agent_p = cfg.relabel_p if cfg.method.agent_hindsight else 0.0
    disc_agent_p = agent_p if cfg.disc_relabel_p is None else cfg.disc_relabel_p
    expert_replay = cfg.expert_replay_on
    def feats(b: rb.Transition):  # D sees raw inputs, as the authors' did
        return disc_features(cfg.disc_input, b.obs, b.action, b.next_obs, b.goal)
    capacity = buffer_capacity(cfg, env) if use_env else 1
    od, gd, ad, T = env.obs_dim, env.goal_dim, env.act_dim, env.horizon

    def act(learner, obs, goal):
        o, g = learner.norm(obs, goal, cfg.norm_clip)
        return nets.actor(learner.actor, o, g)

    def explore(learner, obs, goal, key):
        k1, k2, k3 = jax.random.split(key, 3)
        a = act(learner, obs, goal)
        a = jnp.clip(a + cfg.noise_eps * jax.random.normal(k1, a.shape), -1.0, 1.0)
        rand = jax.random.uniform(k2, a.shape, minval=-1.0, maxval=1.0)
        return jnp.where((jax.random.uniform(k3, a.shape[:1]) < cfg.random_eps)[:, None], rand, a)

    # ---------------------------------------------------------------- init (one seed)
    def init_one(seed):
        key = jax.random.PRNGKey(seed)
        key, ka, kc = jax.random.split(key, 3)
        o, g, a = jnp.zeros((1, od)), jnp.zeros((1, gd)), jnp.zeros((1, ad))
        key, kd = jax.random.split(key)
        actor = actor_mod.init(ka, o, g)["params"]
        critic = critic_mod.init(kc, o, g, a)["params"]
        disc = disc_mod.init(kd, disc_features(cfg.disc_input, o, a, o, g))["params"]
        copy = lambda t: jax.tree.map(lambda x: x + 0.0, t)  # own buffers: donation-safe
        expert = rb.from_episodes(demos) if demos is not None else rb.init(1, T, od, gd, ad)
        norm = Normalizer.create(od, gd)
        if cfg.method.normalise_from_demos:  # no environment data: normalise with the demonstrations
            valid = jnp.arange(T + 1)[None, :] <= expert.length[:, None]
            norm = Normalizer(obs=norm.obs.update(expert.obs, valid), goal=norm.goal.update(expert.ag, valid))
        return Learner(
            actor=actor, critic=critic, target_actor=copy(actor), target_critic=copy(critic),
            actor_opt=actor_tx.init(actor), critic_opt=critic_tx.init(critic),
            disc=disc, disc_opt=disc_tx.init(disc), norm=norm, buffer=rb.init(capacity, T, od, gd, ad), expert=expert, key=key,
            env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
            rollouts=jnp.zeros((), jnp.int32))

    # ---------------------------------------------------------------- rewards at sampling time
    def reward_fn(learner: Learner, batch: rb.Transition):
        """``w_task * 1[success] + delta * log D`` for the batch's (relabeled) goals, with the
        current discriminator; ``done`` = success (episodes terminate there).  With
        ``train_success="exact"`` only ``goal == next achieved goal`` is a success."""
        if cfg.train_success == "exact":
            success = jnp.all(jnp.abs(batch.next_ag - batch.goal) < 1e-6, axis=-1).astype(jnp.float32)
        else:
            success = env.is_success(batch.next_ag, batch.goal).astype(jnp.float32)
        reward = w_task * success
        if use_disc:
            reward = reward + cfg.delta * gail_reward(learner.disc, disc_apply, feats(batch))
        return reward, success

    # ---------------------------------------------------------------- one update
    def update(learner: Learner, key):
        ka, ke = jax.random.split(key)
        info = {}
        batch = rb.sample(learner.buffer, ka, cfg.batch_size, agent_p) if use_env else None
        expert = rb.sample(learner.expert, ke, cfg.expert_batch_size, expert_p) if cfg.uses_bc or expert_replay else None
        if expert_replay:  # Algorithm 1: Q is fitted (and pi improved) on agent + expert rows
            batch = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), batch, expert)
        beta = cfg.bc_beta * cfg.bc_anneal ** (learner.rollouts // cfg.bc_anneal_every).astype(jnp.float32)
        critic, critic_opt = learner.critic, learner.critic_opt
        if use_env:
            reward, done = reward_fn(learner, batch)
            (_, cinfo), grads = jax.value_and_grad(critic_loss, has_aux=True)(
                critic, learner.target_actor, learner.target_critic, nets, learner.norm,
                batch, reward, done, gamma, clip_lo, clip_hi)
            upd, critic_opt = critic_tx.update(grads, critic_opt, critic)
            critic = optax.apply_updates(critic, upd)
            info.update(cinfo, reward_mean=jnp.mean(reward))
        if cfg.uses_bc and not cfg.method.bc_annealed:
            beta = jnp.ones(())
        (_, ainfo), grads = jax.value_and_grad(actor_loss, has_aux=True)(
            learner.actor, critic, nets, learner.norm, batch, expert if cfg.uses_bc else None, beta, cfg.q_filter,
            use_q=use_env)
        upd, actor_opt = actor_tx.update(grads, learner.actor_opt, learner.actor)
        info.update(ainfo)
        if cfg.uses_bc:
            info["bc_beta"] = beta
        learner = learner.replace(actor=optax.apply_updates(learner.actor, upd), actor_opt=actor_opt,
                                  critic=critic, critic_opt=critic_opt, updates=learner.updates + 1)
        return learner, info

    def polyak_targets(learner: Learner) -> Learner:
        mix = lambda t, s: jax.tree.map(lambda a, b: cfg.polyak * a + (1 - cfg.polyak) * b, t, s)
        return learner.replace(target_actor=mix(learner.target_actor, learner.actor),
                               target_critic=mix(learner.target_critic, learner.critic))

    # ---------------------------------------------------------------- one discriminator update
    def disc_update(learner: Learner, key):
        ka, ke, kg = jax.random.split(key, 3)
        agent = rb.sample(learner.buffer, ka, cfg.disc_batch_size, disc_agent_p)
        expert = rb.sample(learner.expert, ke, cfg.disc_batch_size, expert_p)
        (_, info), grads = jax.value_and_grad(disc_loss, has_aux=True)(
            learner.disc, disc_apply, feats(agent), feats(expert), kg, cfg.gp_weight)
        upd, disc_opt = disc_tx.update(grads, learner.disc_opt, learner.disc)
        return learner.replace(disc=optax.apply_updates(learner.disc, upd), disc_opt=disc_opt), info

    # ---------------------------------------------------------------- one cycle
    def cycle(learner: Learner, _):
        key, k_roll, k_upd = jax.random.split(learner.key, 3)
        learner = learner.replace(key=key)
        info = {}
        if use_env:
            eps, succ = collect_episodes(env, lambda o, g, k: explore(learner, o, g, k), k_roll, cfg.n_envs)
            eps = sampled_part(eps, cfg.full_episodes, cfg.sample_window)
            learner = learner.replace(buffer=rb.add(learner.buffer, eps),
                                      norm=fold_episodes(learner.norm, eps, cfg.goal_norm_desired),
                                      env_steps=learner.env_steps + cfg.n_envs * T,
                                      rollouts=learner.rollouts + cfg.n_envs)
            info["train_success"] = jnp.mean(succ.astype(jnp.float32))
        if use_disc and cfg.disc_updates_per_cycle > 0:
            k_upd, k_disc = jax.random.split(k_upd)
            learner, dinfo = jax.lax.scan(disc_update, learner, jax.random.split(k_disc, cfg.disc_updates_per_cycle))
            info.update(jax.tree.map(jnp.mean, dinfo))
        learner, uinfo = jax.lax.scan(update, learner, jax.random.split(k_upd, cfg.updates_per_cycle))
        info.update(jax.tree.map(jnp.mean, uinfo))
        if use_env:  # once per cycle, as in the authors' code
            learner = polyak_targets(learner)
        return learner, info

    def chunk_one(learner: Learner):
        learner, info = jax.lax.scan(cycle, learner, None, length=cfg.cycles_per_chunk)
        return learner, jax.tree.map(jnp.mean, info)

    def chunk(learner):
        TRACE_COUNT["chunk"] += 1
        return jax.vmap(chunk_one)(learner)

    # ---------------------------------------------------------------- evaluation
    goals = env.eval_goals()
    coverage_test = getattr(env, "coverage_success", env.is_success)  # e.g. block pusher: block only

    def eval_policy(learner, o, g, k):
        a = act(learner, o, g)
        if cfg.eval_noise > 0:
            a = jnp.clip(a + cfg.eval_noise * jax.random.normal(k, a.shape), -1.0, 1.0)
        return a

    def evaluate_one(learner: Learner, key, also_fn=None):
        """Rollouts on the evaluation goals: (episodes, coverage flags[, ``also_fn`` flags])."""
        return collect_episodes(env, lambda o, g, k: eval_policy(learner, o, g, k), key, goals.shape[0],
                                goals, coverage_test, also_fn)

    def eval_keys(learner):
        return jax.vmap(lambda k: jax.random.fold_in(k, 7))(learner.key)

    def evaluate_goals(learner):
        return jax.vmap(lambda l, k: evaluate_one(l, k)[1])(learner, eval_keys(learner))

    def evaluate(learner):
        return jnp.mean(evaluate_goals(learner).astype(jnp.float32), axis=-1)

    short = getattr(env, "authors_eval_steps", None)
    critic_on_demos = use_env and (expert_replay or cfg.uses_bc)  # a critic, and demos with actions

    def demo_q(learner):
        """At the demos' transitions (the stored span): the share where the critic values the
        policy's action above the expert's own (``prefers_policy``), the mean Q(s, a_expert) -
        Q(s, pi(s)) (``gap``), both means, and the mean distance between the two actions."""
        ex = learner.expert
        valid = (jnp.arange(T)[None, :] < ex.length[:, None]).astype(jnp.float32)
        goal = jnp.broadcast_to(ex.goal[:, None], ex.actions.shape[:2] + ex.goal.shape[-1:])
        o, g = learner.norm(ex.obs[:, :-1], goal, nets.norm_clip)
        q_e = nets.critic(learner.critic, o, g, ex.actions)
        pi = nets.actor(learner.actor, o, g)
        q_pi = nets.critic(learner.critic, o, g, pi)
        mean = lambda x: jnp.sum(x * valid) / jnp.maximum(jnp.sum(valid), 1.0)  # noqa: E731
        return {"prefers_policy": mean((q_pi > q_e).astype(jnp.float32)), "gap": mean(q_e - q_pi),
                "q_expert": mean(q_e), "q_policy": mean(q_pi),
                "action_l2": mean(jnp.linalg.norm(pi - ex.actions, axis=-1))}

    def evaluate_metrics(learner):
        """Per-seed evaluation metrics: ``coverage`` and, for tasks whose coverage reads part
        of the goal (block pusher: the block), ``goal_coverage``: the whole goal within the
        success threshold at some step, the paper's wording; for tasks whose authors
        evaluated fewer steps than the horizon (Pick & Place: 50), ``coverage_<steps>``:
        success within those first steps.  Runs with a critic and expert actions (expert replay,
        BC) add ``demo_q_prefers_policy`` and ``demo_q_gap`` (:func:`demo_q`): whether the critic
        is being exploited at the demos' states."""
        also = env.is_success if hasattr(env, "coverage_success") else None
        eps, succ, *full = jax.vmap(lambda l, k: evaluate_one(l, k, also))(learner, eval_keys(learner))
        share = lambda flags: jnp.mean(flags.astype(jnp.float32), -1)  # noqa: E731
        out = {"coverage": share(succ)}
        if full:
            out["goal_coverage"] = share(full[0])
        if short is not None:
            out[f"coverage_{short}"] = share(succ & (eps.length <= short))  # length = first success + 1
        if critic_on_demos:
            dq = jax.vmap(demo_q)(learner)
            out["demo_q_prefers_policy"], out["demo_q_gap"] = dq["prefers_policy"], dq["gap"]
        return out

    def disc_logit(learner, obs, action, next_obs, goal):
        return disc_apply(learner.disc, disc_features(cfg.disc_input, obs, action, next_obs, goal))

    def target(learner, batch):
        reward, done = reward_fn(learner, batch)
        return td_target(learner.target_actor, learner.target_critic, nets, learner.norm, batch,
                         reward, done, gamma, clip_lo, clip_hi)

    devices, n_real = seed_devices(cfg), cfg.seeds
    pad = padded_seeds(cfg) - n_real  # the learner keeps its padded seed axis from init on

    def padded(ids):
        return jnp.concatenate([ids, jnp.repeat(ids[-1:], pad)]) if pad else ids

    def real(tree):  # the real seeds' rows of an output
        return jax.tree.map(lambda x: x[:n_real], tree) if pad else tree

    split = lambda f: over_seeds(f, devices)

    def chunk_real(learner):  # the learner stays padded, the chunk's infos keep the real seeds
        learner, info = split(chunk)(learner)
        return learner, real(info)

    return TrainFns(
        init=jax.jit(lambda ids: split(jax.vmap(init_one))(padded(ids))),
        chunk=jax.jit(chunk_real, donate_argnums=0),
        evaluate=jax.jit(lambda L: real(split(evaluate)(L))),
        evaluate_metrics=jax.jit(lambda L: real(split(evaluate_metrics)(L))),
        evaluate_goals=jax.jit(lambda L: real(split(evaluate_goals)(L))),
        disc_logit=jax.jit(disc_logit),
        policy=jax.jit(act),
        nets=nets,
        chunk_one=chunk_one,
        update_one=update,
        disc_update_one=disc_update,
        reward=jax.jit(reward_fn),
        target=jax.jit(target),
        demo_q=jax.jit(demo_q),
    )
