"""A trained policy on its own: load it from a run directory, act with it, export it.

    import gcil_jax
    pi = gcil_jax.load_policy("runs/four_rooms_goalgail_...")   # the best checkpoint, seed 0
    action = pi.act(obs, goal)                                   # one step, or a batch [..., dim]
    pi.export("policy.jaxexport")                                # loads with jax alone

Only the actor's parameters and the observation/goal normaliser are read from the
checkpoint (orbax partial restore): no replay buffer, no demonstrations, no training
program, so loading takes about a second.  The run directory may be anywhere.

An exported file is a serialized :mod:`jax.export` function ``(obs [B, obs_dim], goal
[B, goal_dim]) -> action [B, act_dim]`` (float32, any batch size ``B``, the normaliser
included), lowered for CPU and CUDA::

    import jax, numpy as np
    fn = jax.export.deserialize(open("policy.jaxexport", "rb").read())
    action = fn.call(np.zeros((1, obs_dim), np.float32), np.zeros((1, goal_dim), np.float32))
"""
from __future__ import annotations

import dataclasses
import functools
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from gcil_jax import checkpoint as ckpt
from gcil_jax.config import Config, make_env
from gcil_jax.learner import actor_kw, make_normalizer
from gcil_jax.networks import Actor, Normalizer
from gcil_jax.rollout import exploration
from gcil_jax.rundir import TrainingError, load_run_config, warn

EXPORT_PLATFORMS = ("cpu", "cuda")


@dataclasses.dataclass(frozen=True)
class Policy:
    """The deterministic goal-conditioned policy of one training seed of a run.

    ``act(obs, goal)`` takes raw observations and goals (one, or a batch with any leading
    axes) and returns actions in [-1, 1]^act_dim as a NumPy array.  ``apply`` is the same
    function on jax arrays, pure and jittable, for use inside a user's own jitted code."""

    params: Any  # the actor's flax parameters
    norm: Normalizer
    cfg: Config
    obs_dim: int
    goal_dim: int
    act_dim: int
    info: dict  # run_dir, step, iteration, checkpoint (why this step), seed, run_coverage (the step's, mean over seeds)

    @functools.cached_property
    def apply(self) -> Callable[[jax.Array, jax.Array], jax.Array]:
        actor = Actor(**actor_kw(self.cfg, self.act_dim))
        params, norm, clip = self.params, self.norm, self.cfg.norm_clip

        def apply(obs, goal):
            o, g = norm(jnp.asarray(obs, jnp.float32), jnp.asarray(goal, jnp.float32), clip)
            return actor.apply({"params": params}, o, g)

        return apply

    @functools.cached_property
    def _jitted(self):
        """(deterministic, exploring) jitted once per policy."""
        apply = self.apply
        return jax.jit(apply), jax.jit(lambda o, g, key, noise, eps: exploration(apply(o, g), key, noise, eps))

    def act(self, obs, goal, noise: float = 0.0, random_eps: float = 0.0, key: jax.Array | int | None = None) -> np.ndarray:
        """Actions for ``obs`` ``[..., obs_dim]`` and ``goal`` ``[..., goal_dim]``.  With ``noise``
        (Gaussian std) or ``random_eps`` (probability of a uniform random action), the
        training-time exploration; these need ``key`` (a PRNG key or an int seed)."""
        obs, goal = np.asarray(obs, np.float32), np.asarray(goal, np.float32)
        if obs.shape[-1:] != (self.obs_dim,) or goal.shape[-1:] != (self.goal_dim,):
            raise ValueError(f"this policy takes obs [..., {self.obs_dim}] and goal [..., {self.goal_dim}], got "
                             f"{obs.shape} and {goal.shape}")
        if obs.shape[:-1] != goal.shape[:-1]:
            raise ValueError(f"obs {obs.shape} and goal {goal.shape} have different leading axes")
        deterministic, noisy = self._jitted
        if noise == 0.0 and random_eps == 0.0:
            return np.asarray(deterministic(obs, goal))
        if key is None:
            raise ValueError("exploration noise needs a key: act(obs, goal, noise=..., key=0)")
        key = jax.random.PRNGKey(key) if isinstance(key, (int, np.integer)) else key
        return np.asarray(noisy(obs, goal, key, jnp.float32(noise), jnp.float32(random_eps)))

    def export(self, path: str, platforms: tuple[str, ...] = EXPORT_PLATFORMS) -> jax.export.Exported:
        """Write the policy as a serialized ``jax.export`` function (see the module doc)."""
        b = jax.export.symbolic_shape("batch")
        spec = (jax.ShapeDtypeStruct(b + (self.obs_dim,), jnp.float32),
                jax.ShapeDtypeStruct(b + (self.goal_dim,), jnp.float32))
        exported = jax.export.export(jax.jit(self.apply), platforms=platforms)(*spec)
        tmp = f"{path}.tmp"
        with open(tmp, "wb") as f:
            f.write(exported.serialize())
        os.replace(tmp, path)
        return exported


def load_exported(path: str) -> Callable[[np.ndarray, np.ndarray], jax.Array]:
    """``(obs [B, obs_dim], goal [B, goal_dim]) -> action`` from a file :meth:`Policy.export` wrote."""
    with open(path, "rb") as f:
        data = bytearray(f.read())
    try:
        exported = jax.export.deserialize(data)
    except Exception as e:  # noqa: BLE001  (flatbuffer / version errors)
        raise ValueError(f"{path!r} is not a jax.export file: {type(e).__name__}") from None
    return exported.call


def _policy_template(cfg: Config, env) -> dict:
    """The checkpoint subtree a policy needs, as abstract arrays with the run's seed axis."""
    actor = Actor(**actor_kw(cfg, env.act_dim))

    norm = make_normalizer(cfg, env)

    def one(_):
        p = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, env.obs_dim)), jnp.zeros((1, norm.goal_width)))["params"]
        return {"actor": p, "norm": serialization.to_state_dict(norm)}

    shapes = jax.eval_shape(jax.vmap(one), jnp.arange(cfg.seeds))
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), shapes)


def load_policy(run_dir: str, checkpoint: str | int = "best", seed_index: int = 0, log=warn) -> Policy:
    """The policy of training seed ``seed_index`` (0 = the run's first seed) from one of a run
    directory's checkpoints: "best" (highest evaluation coverage; a damaged one falls back to
    the newest intact), "latest" or a step number."""
    cfg = load_run_config(run_dir)
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"--seed-index {seed_index}: this run trained {cfg.seeds} seed{'s' if cfg.seeds > 1 else ''} "
                         f"(indices 0..{cfg.seeds - 1})")
    ckpt_dir = os.path.join(run_dir, "checkpoints")
    if not ckpt.saved_steps(ckpt_dir):
        raise TrainingError(f"{run_dir!r} holds no checkpoint")
    env = make_env(cfg)
    template = _policy_template(cfg, env)
    mgr = ckpt.manager(ckpt_dir)
    try:
        (state, meta), step, why = ckpt.restore_choice(
            mgr, checkpoint, lambda st: ckpt.read_state(mgr, st, template, partial=True), log)
        coverage = mgr.metrics(step)
    finally:
        mgr.close()
    one = jax.tree.map(lambda x: jnp.asarray(x[seed_index]), state)
    norm = serialization.from_state_dict(make_normalizer(cfg, env), one["norm"])
    info = {"run_dir": os.path.abspath(run_dir), "step": step, "iteration": meta.get("iteration"),
            "checkpoint": why, "seed": cfg.seed + seed_index,
            "run_coverage": None if not coverage else float(coverage["coverage"])}
    return Policy(params=one["actor"], norm=norm, cfg=cfg, obs_dim=env.obs_dim, goal_dim=env.goal_dim,
                  act_dim=env.act_dim, info=info)
