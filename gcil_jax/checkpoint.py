"""Orbax checkpoints of the full learner state plus the driver's progress (JSON)."""
from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp
from flax import serialization


def manager(directory: str, max_to_keep: int = 2) -> ocp.CheckpointManager:
    return ocp.CheckpointManager(
        os.path.abspath(directory),
        options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True),
    )


def save(mgr: ocp.CheckpointManager, step: int, learner: Any, meta: dict, seeds: int | None = None) -> None:
    """Save synchronously (the buffer is donated to the next chunk, so wait here).  With
    ``seeds``, only the first ``seeds`` rows of the seed axis (a padded learner's real seeds)."""
    host = jax.device_get(learner)
    if seeds is not None:
        host = jax.tree.map(lambda x: x[:seeds], host)
    state = serialization.to_state_dict(host)
    mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)),
             force=True)
    mgr.wait_until_finished()


def latest_step(mgr: ocp.CheckpointManager) -> int | None:
    return mgr.latest_step()


def restore(mgr: ocp.CheckpointManager, template: Any, step: int | None = None,
            seeds: int | None = None) -> tuple[Any, dict]:
    """Restore into the structure of ``template`` (a freshly initialised learner).  With
    ``seeds``, the checkpoint holds that many seeds and the template's longer (padded) seed
    axis is filled by repeating the last one, as :func:`gcil_jax.train.padded_seeds` does."""
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError("no checkpoint found")
    target = serialization.to_state_dict(template)
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
    if seeds is not None:
        abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct((seeds,) + a.shape[1:], a.dtype), abstract)
    try:
        out = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract),
                                                        meta=ocp.args.JsonRestore()))
    except (KeyError, ValueError, TypeError, OSError) as e:  # a damaged or foreign step folder
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"checkpoint step {step} in {str(mgr.directory)!r} cannot be read: {type(e).__name__}: "
                         f"{first} (a damaged step: remove its folder to resume from the one before; every step "
                         "failing alike: saved by an incompatible gcil-jax version)") from None
    state = out["state"]
    # orbax reads host-saved arrays back at whatever shape they were written: check them here
    want = dict(jax.tree_util.tree_flatten_with_path(abstract)[0])
    for path, x in jax.tree_util.tree_flatten_with_path(state)[0]:
        if path in want and np.shape(x) != tuple(want[path].shape):
            raise ValueError(f"checkpoint step {step}: {jax.tree_util.keystr(path)} has shape {np.shape(x)}, this "
                             f"run's learner needs {tuple(want[path].shape)} (another seed count or buffer size?)")
    if seeds is not None:
        state = jax.tree.map(lambda x, t: np.concatenate([x, np.repeat(x[-1:], t.shape[0] - seeds, 0)]), state, target)
    restored = serialization.from_state_dict(template, state)
    # on the template's devices (a run's seeds may be split over several)
    restored = jax.tree.map(lambda t, x: jax.device_put(x, t.sharding), template, restored)
    return restored, dict(out["meta"])
