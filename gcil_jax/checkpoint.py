"""Orbax checkpoints of the full learner state plus the driver's progress (JSON).

Every saved step gets a manifest (``MANIFEST``: each file's size and BLAKE2 hash), checked
before the step is read: a truncated or bit-flipped step is reported as damaged instead of
being loaded, and :func:`restore_intact` falls back to the newest step that is intact.
Steps saved before manifests existed are read unchecked.

A run keeps its two newest steps and, beside them, the step with the best evaluation
coverage (orbax's preservation policies; each iteration's step carries its coverage as orbax
metrics).  ``--checkpoint best|latest|STEP`` picks one for evaluation and plots
(:func:`pick_step`); a resume always continues from the newest.
"""
from __future__ import annotations

import hashlib
import json
import os
from typing import Any, Callable

import jax
import numpy as np
import orbax.checkpoint as ocp
from flax import serialization

from gcil_jax import distributed as dist
from orbax.checkpoint import checkpoint_managers as ocm


MANIFEST = "gcil_manifest.json"


class CheckpointError(ValueError):
    """A checkpoint step cannot be written or read (damaged, foreign, disk full); one line."""


class NonFiniteState(CheckpointError):
    """The state to save holds NaN or inf (outside the replay buffer): it is not saved."""


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text.splitlines()[0]}" if text else type(e).__name__


def _file_hash(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, lambda: hashlib.blake2b(digest_size=16)).hexdigest()


def _step_files(step_dir: str) -> list[str]:
    out = []
    for root, _, files in os.walk(step_dir):
        out += [os.path.relpath(os.path.join(root, n), step_dir) for n in files if n != MANIFEST]
    return sorted(out)


def write_manifest(step_dir: str) -> None:
    files = {rel: [os.path.getsize(os.path.join(step_dir, rel)), _file_hash(os.path.join(step_dir, rel))]
             for rel in _step_files(step_dir)}
    tmp = os.path.join(step_dir, MANIFEST + ".tmp")
    with open(tmp, "w") as f:
        json.dump({"version": 1, "files": files}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, os.path.join(step_dir, MANIFEST))


def verify(step_dir: str) -> str | None:
    """What is wrong with the files of a saved step (None: intact, or saved without a manifest)."""
    path = os.path.join(step_dir, MANIFEST)
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            files = json.load(f)["files"]
        entries = [(str(rel), int(size), str(digest)) for rel, (size, digest) in files.items()]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        return f"its manifest cannot be read ({_first_line(e)})"
    for rel, size, digest in entries:
        full = os.path.join(step_dir, rel)
        if not os.path.isfile(full):
            return f"{rel} is missing"
        if os.path.getsize(full) != size:
            return f"{rel} has {os.path.getsize(full)} bytes, {size} were saved (truncated?)"
        if _file_hash(full) != digest:
            return f"{rel} does not match the hash recorded at save (damaged)"
    return None


def _coverage(metrics: dict) -> float:
    return float(metrics["coverage"])


def manager(directory: str, max_to_keep: int = 2) -> ocp.CheckpointManager:
    """The ``max_to_keep`` newest steps and the one with the highest coverage (ties: the newer;
    steps saved without metrics, mid-iteration, count only as newest)."""
    keep = ocm.AnyPreservationPolicy([ocm.LatestN(n=max_to_keep),
                                      ocm.BestN(get_metric_fn=_coverage, n=1, keep_checkpoints_without_metrics=False)])
    # in a multi-process run each process has its own manager (process 0 writes; any process reads)
    me = jax.process_index()
    multi = ocp.options.MultiprocessingOptions(primary_host=me, active_processes={me}) if jax.process_count() > 1 else \
        ocp.options.MultiprocessingOptions()
    return ocp.CheckpointManager(
        os.path.abspath(directory),
        options=ocp.CheckpointManagerOptions(preservation_policy=keep, best_fn=_coverage, best_mode="max", create=True,
                                             multiprocessing_options=multi),
    )


def save(mgr: ocp.CheckpointManager, step: int, learner: Any, meta: dict, seeds: int | None = None,
         coverage: float | None = None) -> None:
    """Save synchronously (the buffer is donated to the next chunk, so wait here).  With
    ``seeds``, only the first ``seeds`` rows of the seed axis (a padded learner's real seeds);
    ``coverage`` (an iteration's evaluation, mean over seeds) ranks the step for ``best``."""
    host = jax.device_get(learner)
    if seeds is not None:
        host = jax.tree.map(lambda x: x[:seeds], host)
    state = check_finite(host)
    try:
        mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)),
                 metrics=None if coverage is None else {"coverage": float(coverage)}, force=True)
        mgr.wait_until_finished()
        write_manifest(os.path.join(str(mgr.directory), str(step)))
    except Exception as e:  # tensorstore / orbax: disk full, permissions, a vanished folder
        raise CheckpointError(f"cannot write checkpoint step {step} into {str(mgr.directory)!r}: "
                              f"{_first_line(e)}") from None


def check_finite(host: Any) -> dict:
    """The learner's state dict; :class:`NonFiniteState` where a value outside the replay
    buffer is not finite."""
    state = serialization.to_state_dict(host)
    bad = [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_flatten_with_path(
        {k: v for k, v in state.items() if k != "buffer"})[0]
        if np.issubdtype(np.asarray(x).dtype, np.floating) and not np.isfinite(x).all()]
    if bad:
        raise NonFiniteState(f"non-finite values in {', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}")
    return state


def saved_steps(directory: str) -> list[int]:
    """The step folders in a checkpoint directory, oldest first (none if it does not exist);
    read from the folder names, without creating a manager (or the directory)."""
    if not os.path.isdir(directory):
        return []
    return sorted(int(n) for n in os.listdir(directory) if n.isdigit())


def pick_step(mgr: ocp.CheckpointManager, which: str | int) -> tuple[int, str]:
    """The step ``which`` names ("best", "latest" or a step number) and how to say it; "best"
    in a run without ranked steps is the newest."""
    steps = mgr.all_steps()
    if not steps:
        raise CheckpointError(f"no checkpoint in {str(mgr.directory)!r}")
    if which == "latest":
        return max(steps), "the newest"
    if which == "best":
        best = mgr.best_step()  # orbax ranks the steps saved with metrics by ``best_fn`` (ties: the newer)
        if best is None:
            return max(steps), "the newest (no step of this run records its coverage)"
        cov = _coverage(mgr.metrics(best))
        return best, f"the best by evaluation coverage ({cov:.3f})"
    try:
        step = int(which)
    except (TypeError, ValueError):
        raise CheckpointError(f"--checkpoint {which!r}: give best, latest or a saved step number") from None
    if step not in steps:
        raise CheckpointError(f"--checkpoint {step}: no such step in {str(mgr.directory)!r} (saved: "
                              f"{', '.join(map(str, sorted(steps)))})")
    return step, "as asked"


def read_state(mgr: ocp.CheckpointManager, step: int, abstract: Any, partial: bool = False) -> tuple[Any, dict]:
    """(state dict, meta) of one saved step, read into ``abstract`` (shape/dtype structs of the
    learner's state dict, or with ``partial`` of a subtree of it, such as the actor and the
    normaliser alone).  The step's files are checked against its manifest first, and every
    array read back against the shape asked for."""
    bad = verify(os.path.join(str(mgr.directory), str(step)))
    if bad is not None:
        raise CheckpointError(f"checkpoint step {step} is damaged: {bad}")
    if partial:
        restore_args = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), abstract)
        args = ocp.args.PyTreeRestore(abstract, restore_args=restore_args, partial_restore=True)
    else:
        args = ocp.args.StandardRestore(abstract)
    try:
        out = mgr.restore(step, args=ocp.args.Composite(state=args, meta=ocp.args.JsonRestore()))
    except Exception as e:  # a damaged step saved without a manifest, or a foreign one
        raise CheckpointError(f"checkpoint step {step} cannot be read: {_first_line(e)}") from None
    # orbax reads host-saved arrays back at whatever shape they were written: check them here
    want = dict(jax.tree_util.tree_flatten_with_path(abstract)[0])
    for path, x in jax.tree_util.tree_flatten_with_path(out["state"])[0]:
        if path in want and np.shape(x) != tuple(want[path].shape):
            raise CheckpointError(f"checkpoint step {step}: {jax.tree_util.keystr(path)} has shape {np.shape(x)}, this "
                                  f"run's learner needs {tuple(want[path].shape)} (another seed count or buffer size?)")
    return out["state"], dict(out["meta"])


def restore(mgr: ocp.CheckpointManager, template: Any, step: int | None = None,
            seeds: int | None = None) -> tuple[Any, dict]:
    """Restore into the structure of ``template`` (a freshly initialised learner).  With
    ``seeds``, the checkpoint holds that many seeds and the template's longer (padded) seed
    axis is filled by repeating the last one, as :func:`gcil_jax.train.padded_seeds` does."""
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise CheckpointError(f"no checkpoint in {str(mgr.directory)!r}")
    target = serialization.to_state_dict(template)
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
    if seeds is not None:
        abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct((seeds,) + a.shape[1:], a.dtype), abstract)
    state, meta = read_state(mgr, step, abstract)
    if seeds is not None:
        state = jax.tree.map(lambda x, t: np.concatenate([x, np.repeat(x[-1:], t.shape[0] - seeds, 0)]), state, target)
    restored = serialization.from_state_dict(template, state)
    # on the template's devices (a run's seeds may be split over several)
    restored = jax.tree.map(lambda t, x: dist.put(x, t.sharding), template, restored)
    return restored, meta


def _newest_intact(mgr: ocp.CheckpointManager, read: Callable[[int], Any], skip: int | None = None):
    """(read(step), step, faults of the newer damaged steps) for the newest step that reads
    back intact (``skip``: a step already found damaged); none raises naming every fault."""
    faults = []
    for step in sorted(mgr.all_steps(), reverse=True):
        if step == skip:
            continue
        try:
            return read(step), step, faults
        except CheckpointError as e:
            faults.append(str(e))
    raise CheckpointError(f"no intact checkpoint in {str(mgr.directory)!r}: " + "; ".join(faults))


def restore_intact(mgr: ocp.CheckpointManager, template: Any, seeds: int | None = None,
                   log: Callable[[str], None] | None = None) -> tuple[Any, dict, int, list[int]]:
    """The newest step that reads back intact: (learner, meta, step, damaged steps newer than
    it).  Each damaged step is reported through ``log``; none intact raises
    :class:`CheckpointError` naming every step's fault."""
    if not mgr.all_steps():
        raise CheckpointError(f"no checkpoint in {str(mgr.directory)!r}")
    (learner, meta), step, faults = _newest_intact(mgr, lambda s: restore(mgr, template, s, seeds=seeds))
    if log is not None:
        for f in faults:
            log(f"warning: {f}")
    newer = sorted((s for s in mgr.all_steps() if s > step), reverse=True)
    return learner, meta, step, newer


def restore_choice(mgr: ocp.CheckpointManager, which: str | int, read: Callable[[int], Any],
                   log: Callable[[str], None]) -> tuple[Any, int, str]:
    """``(read(step), step, why)`` for the step ``which`` names (see :func:`pick_step`).  A
    damaged "best" (or any step, with "latest") falls back to the newest intact step, each
    damaged step reported through ``log`` (nothing is logged when no step is intact: the
    error names them all); a damaged step asked for by number is an error."""
    step, why = pick_step(mgr, which)
    fault = None
    if which != "latest":
        try:
            return read(step), step, why
        except CheckpointError as e:
            if which != "best":
                raise
            fault = str(e)
    try:
        out, got, faults = _newest_intact(mgr, read, skip=step if fault else None)
    except CheckpointError as e:
        raise CheckpointError(f"{e}{'; ' + fault if fault else ''}") from None
    for f in faults + ([fault] if fault else []):
        log(f"warning: {f}")
    return out, got, "the newest intact one" if faults or fault else "the newest"
