"""Per-row values: the config numbers that can differ between rows of one compiled program.

The learner's leading axis holds *rows*: seeds, and in a sweep (``gcil-jax sweep``) grid
points x seeds.  The fields in :data:`PER_ROW` change no array shape, so every row carries
its own value of each as a float32 scalar, handed to the compiled chunk beside the learner
and vmapped with it: one program trains a whole grid.  A single run goes through the same
path with every row holding the run's values, so row ``i`` of a sweep computes what a single
run with that grid point's config computes.

Inside the traced chunk :func:`view` gives a :class:`~gcil_jax.config.Config` whose
per-row fields are those traced scalars (the rest stay Python values), so the code that
builds the losses reads ``cfg.delta`` the same way in both cases.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from gcil_jax.config import Config

# Numbers that change no shape and no branch of the program (learning rates, reward and
# relabeling weights, exploration, penalties); everything else groups a sweep into programs.
PER_ROW = ("actor_lr", "critic_lr", "disc_lr", "lr_final", "delta", "delta_anneal", "polyak", "gamma", "relabel_p",
           "expert_relabel_p", "disc_relabel_p", "random_eps", "noise_eps", "gp_weight", "bc_beta", "bc_anneal",
           "demo_eps", "demo_sigma")


def resolve(cfg: Config, env) -> dict[str, float]:
    """The per-row numbers of ``cfg`` on ``env``, its ``auto`` values resolved (gamma: the
    task's; the discriminator's relabel probability: the policy's)."""
    v = {k: getattr(cfg, k) for k in PER_ROW}
    if v["gamma"] is None:
        v["gamma"] = env.gamma
    if v["disc_relabel_p"] is None:
        v["disc_relabel_p"] = cfg.relabel_p if cfg.method.agent_hindsight else 0.0
    return {k: float(x) for k, x in v.items()}


def stack(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Row dicts as one dict of float32 host arrays with a leading row axis."""
    return {k: np.array([r[k] for r in rows], np.float32) for k in PER_ROW}


def view(cfg: Config, h: dict) -> Config:
    """``cfg`` with its per-row fields replaced by one row's values ``h`` (traced scalars
    inside the chunk); the shape- and branch-setting fields stay ``cfg``'s."""
    return dataclasses.replace(cfg, **h)


def static_key(cfg: Config) -> Config:
    """What decides the compiled program: ``cfg`` with its per-row fields reset to the base
    defaults (configs with equal keys share one program).  Whether the discriminator's gradient
    penalty is computed at all stays in the key: weight 0 (not computed) and positive weights
    make separate programs, so that every row computes exactly what its single run does."""
    base = Config()
    key = dataclasses.replace(cfg, **{k: getattr(base, k) for k in PER_ROW})
    return dataclasses.replace(key, gp_weight=1.0 if cfg.gp_weight > 0 else 0.0)


def program_config(cfgs: list[Config], rows: int) -> Config:
    """The config one program over ``cfgs`` (equal :func:`static_key`) is built from, with
    ``rows`` rows: the first's."""
    return dataclasses.replace(cfgs[0], seeds=rows)
