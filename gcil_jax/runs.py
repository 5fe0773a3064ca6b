"""A run's program: the task, the demonstrations and the compiled functions, built from a
config or restored from a run directory's newest intact checkpoint."""
from __future__ import annotations

import dataclasses
import os

import jax
import numpy as np

from gcil_jax import buffer as rb
from gcil_jax import checkpoint as ckpt
from gcil_jax import demos as dm
from gcil_jax import learner as budget
from gcil_jax import sharding
from gcil_jax.config import Config, make_env
from gcil_jax.rundir import TrainingError, load_run_config, warn as _warn
from gcil_jax.train import make_train


def per_seed_demos(cfg: Config) -> bool:
    """Whether every training seed draws its own built-in demos."""
    return cfg.uses_demos and not cfg.demos and cfg.demo_seeding == "per_seed"


def builtin_demos(cfg: Config, env):
    """``(seed, h=None) -> demos`` (jittable): the built-in demos training seed ``seed`` learns
    from, drawn by the expert's noise of the row values ``h`` (default ``cfg``'s)."""
    def draw(seed, h=None):
        key = jax.random.PRNGKey(cfg.demo_seed + (seed if cfg.demo_seeding == "per_seed" else 0))
        eps, sigma = (cfg.demo_eps, cfg.demo_sigma) if h is None else (h["demo_eps"], h["demo_sigma"])
        demos = dm.draw(env, cfg.n_demos, key, eps=eps, sigma=sigma)
        return dm.sampled_part(demos, cfg.full_episodes, cfg.sample_window)

    return draw


def load_demos(cfg: Config, env, seed: int | None = None):
    """The demos of a run (of training seed ``seed``, default the first, where each seed has its own)."""
    if not cfg.uses_demos:
        return None
    if cfg.demos:
        eps, _ = dm.load(cfg.demos, env, require_actions=cfg.needs_actions,
                         what=f"--algo {cfg.algo}" + (f" --disc-input {cfg.disc_input}" if cfg.uses_disc else "")
                         + (" --expert-replay" if cfg.expert_replay_on else ""))
        return dm.sampled_part(eps, False, cfg.sample_window)
    return jax.jit(builtin_demos(cfg, env))(cfg.seed if seed is None else seed)


def build(cfg: Config, env=None, rows: list[dict] | None = None):
    """``(env, demos, fns)`` over ``cfg.seeds`` rows (``rows``: their per-row values, see
    :func:`gcil_jax.train.make_train`); where each row draws its own demos (per-seed seeding, or
    rows whose expert noise differs) the compiled init draws them and ``demos`` is None
    (:func:`load_demos` gives one seed's)."""
    env = make_env(cfg) if env is None else env
    noise_differs = rows is not None and cfg.uses_demos and not cfg.demos and \
        len({(r["demo_eps"], r["demo_sigma"]) for r in rows}) > 1
    in_init = per_seed_demos(cfg) or noise_differs
    demos = None if in_init else load_demos(cfg, env)
    fns = make_train(cfg, env, builtin_demos(cfg, env) if in_init else demos, rows)
    return env, demos, fns


def memory_limit() -> int | None:
    """Bytes the learner may use: the accelerator's memory, or this machine's RAM on a CPU
    (None where neither can be read)."""
    dev = jax.local_devices()[0]
    if dev.platform != "cpu":
        stats = dev.memory_stats() or {}
        return stats.get("bytes_limit")
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_buffer_fits(cfg: Config, env) -> None:
    """Refuse a replay buffer larger than the memory it would live in, before allocating it."""
    if not cfg.uses_env:
        return
    shapes = jax.eval_shape(lambda: rb.init(budget.buffer_capacity(cfg, env), env.horizon, env.obs_dim,
                                            env.goal_dim, env.act_dim))
    total = rb.nbytes(shapes) * sharding.padded_seeds(cfg)
    cpu = jax.local_devices()[0].platform == "cpu"
    # CPU devices share the RAM; an accelerator holds its share of the seeds in its own memory
    need = total if cpu else total // len(sharding.seed_devices(cfg))
    limit = memory_limit()
    if limit is not None and need > limit:
        raise TrainingError(f"the replay buffer ({budget.buffer_capacity(cfg, env):,} episodes x "
                            f"{env.horizon + 1} steps per seed) needs {need / 2**30:.1f} GiB, more than the "
                            f"{limit / 2**30:.1f} GiB of {'RAM' if cpu else 'memory per device'} here: "
                            "lower --buffer-episodes (or --seeds)")


def seed_ids(cfg: Config) -> np.ndarray:
    """The run's seed ids, one per row (host array: every process of a multi-process run has it)."""
    return np.arange(cfg.seed, cfg.seed + cfg.seeds, dtype=np.int32)


def restore_run(run_dir: str, log=_warn, checkpoint: str | int = "best", **overrides):
    """(cfg, env, fns, learner, meta) from a run directory's config and one checkpoint:
    ``checkpoint`` "best" (the step with the highest evaluation coverage; a damaged one falls
    back to the newest intact), "latest" (the newest intact) or a step number.  Which step was
    used is logged (``meta["step"]``, ``meta["checkpoint"]``)."""
    cfg = dataclasses.replace(load_run_config(run_dir, rebuild=True), **{k: v for k, v in overrides.items() if v is not None})
    ckpt_dir = os.path.join(run_dir, "checkpoints")
    if not ckpt.saved_steps(ckpt_dir):
        raise TrainingError(f"{run_dir!r} holds no checkpoint")
    mgr = ckpt.manager(ckpt_dir)
    try:
        ckpt.pick_step(mgr, checkpoint)  # a bad --checkpoint fails before anything compiles
        env, demos, fns = build(cfg)
        template = fns.init(seed_ids(cfg))
        (learner, meta), step, why = ckpt.restore_choice(
            mgr, checkpoint, lambda s: ckpt.restore(mgr, template, s, seeds=cfg.seeds), log)
    finally:
        mgr.close()
    log(f"using checkpoint step {step} (iteration {meta['iteration']}), {why}")
    return cfg, env, fns, learner, {**meta, "step": step, "checkpoint": why}


def evaluate_run(run_dir: str, eval_noise: float | None = None, log=_warn, checkpoint: str | int = "best") -> dict:
    """Restore one of a run's checkpoints (see :func:`restore_run`) and evaluate coverage per seed."""
    cfg, env, fns, learner, meta = restore_run(run_dir, log=log, checkpoint=checkpoint, eval_noise=eval_noise)
    metrics = {k: np.asarray(v) for k, v in fns.evaluate_metrics(learner).items()}
    out = {"iteration": meta["iteration"], "step": meta["step"], "checkpoint": meta["checkpoint"],
           "env_steps": int(np.asarray(learner.env_steps)[0])}
    for name, vals in metrics.items():
        out[name] = float(vals.mean())
        out[f"{name}_per_seed"] = {str(cfg.seed + i): float(c) for i, c in enumerate(vals)}
    return out
