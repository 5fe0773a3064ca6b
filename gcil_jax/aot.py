"""The compiled chunk kept on disk as an exported program, so that a second run of the same
program starts without tracing it again.

JAX's persistent compilation cache (:mod:`gcil_jax.compile_cache`) saves the XLA compile,
but every run still traces the chunk's Python and lowers it (about 2 s for the Four Rooms
default).  Here the lowered program is saved with ``jax.export`` beside that cache, keyed by
everything it is built from (not the seed: every seed of a config shares it): this package's
source files, the versions of jax, jaxlib, MuJoCo and gymnasium-robotics, ``XLA_FLAGS``, the
devices, the program's config, the per-row values' and the learner's shapes and dtypes (the
chunk takes the learner's leaves and the per-row values as arguments, so no array of the run
is baked into the program).
A run whose key is found loads the program (milliseconds) and compiles it, from the
persistent cache when that holds it.  A program jax cannot export (the MuJoCo tasks on C
MuJoCo step through host callbacks) is traced as without this, and marked so that later
runs do not try again; so are runs without a cache folder or over several processes, and an
unreadable file is ignored and replaced.
"""
from __future__ import annotations

import dataclasses
import functools
import glob
import hashlib
import importlib.metadata
import json
import os
import sys
import tempfile
from typing import Callable

import jax
import numpy as np

FOLDER = "gcil-jax-exported"
_PACKAGE = os.path.dirname(os.path.abspath(__file__))
OFF_ENV = "GCIL_JAX_EXPORT"  # "0": never export or load (trace every run, as without this module)


def folder() -> str | None:
    """Where exported chunks go: beside the persistent compilation cache; None when that is off
    or ``GCIL_JAX_EXPORT=0``."""
    base = jax.config.jax_compilation_cache_dir
    if not base or os.environ.get(OFF_ENV, "").strip().lower() in ("0", "false", "no", "off"):
        return None
    return os.path.join(base, FOLDER)


@functools.cache
def _sources_digest() -> str:
    """A digest of every Python source of the package (its tasks included, wherever installed)."""
    roots = {_PACKAGE}
    envs = sys.modules.get("gcil_jax.envs")
    if envs is not None and getattr(envs, "__file__", None):
        roots.add(os.path.dirname(os.path.abspath(envs.__file__)))
    h = hashlib.sha256()
    for root in sorted(roots):
        for path in sorted(glob.glob(os.path.join(root, "**", "*.py"), recursive=True)):
            with open(path, "rb") as f:
                h.update(path.encode() + b"\0" + f.read())
    return h.hexdigest()


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def key(prog, leaves: list, hyper: dict, demos=None) -> str:
    """The exported program's name: a digest of everything the chunk is built from (the
    config without its per-row values, which are arguments; demonstrations given as arrays)."""
    from gcil_jax import hyper as hp

    # the seed ids reach the program only through the learner (an argument) and the built-in
    # demos only through init, so every seed of a config shares one program
    static = dataclasses.replace(hp.static_key(prog), seed=0, demo_seed=0)
    cfg = {f.name: getattr(static, f.name) for f in dataclasses.fields(static)}
    demo_digest = hashlib.sha256()
    for x in ([] if demos is None or callable(demos) else jax.tree.leaves(demos)):
        demo_digest.update(np.ascontiguousarray(np.asarray(x)).tobytes())
    parts = {
        "demos": demo_digest.hexdigest(),
        "sources": _sources_digest(),
        "versions": [_version(n) for n in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "gymnasium-robotics", "flax", "optax")],
        "xla_flags": os.environ.get("XLA_FLAGS", ""), "x64": bool(jax.config.jax_enable_x64),
        "devices": [str(d) for d in jax.devices()], "config": repr(sorted(cfg.items())),
        "leaves": [(tuple(x.shape), str(x.dtype), str(getattr(x, "sharding", ""))) for x in leaves],
        "hyper": [(k, tuple(np.shape(v)), str(np.asarray(v).dtype)) for k, v in sorted(hyper.items())],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:32]


def chunk(fns, prog, learner, demos=None, log=lambda msg: None) -> tuple[Callable, str]:
    """The compiled chunk ``(learner, hyper) -> (learner, infos)`` and how it was obtained:
    ``"loaded"`` (an exported program of this key), ``"exported"`` (traced now and saved) or
    ``"traced"`` (no folder, several processes, a program jax cannot export, or saving failed)."""
    from gcil_jax import distributed as dist

    def traced():
        return fns.chunk_fn.lower(learner, fns.hyper).compile(), "traced"

    where = folder()
    if where is None or dist.multi():
        return traced()
    treedef = jax.tree.structure(learner)
    leaves = jax.tree.leaves(learner)
    name = os.path.join(where, key(prog, leaves, fns.hyper, demos))
    path, never = name + ".jaxexport", name + ".traced"  # never: this program cannot be exported
    exported, how = None, "loaded"
    if os.path.exists(path):
        try:
            with open(path, "rb") as f:
                exported = jax.export.deserialize(bytearray(f.read()))
        except Exception as e:  # a damaged or foreign file: export again (and replace it)
            log(f"warning: ignoring the exported chunk {path} ({type(e).__name__}: {e})")
    elif os.path.exists(never):
        return traced()
    if exported is None:
        how = "exported"

        def flat_chunk(leaves, hyper):  # plain lists and dicts in and out: nothing to register
            learner, info = fns.chunk_fn(jax.tree.unflatten(treedef, leaves), hyper)
            return jax.tree.leaves(learner), info

        try:
            exported = jax.export.export(jax.jit(flat_chunk, donate_argnums=0))(leaves, fns.hyper)
            blob = exported.serialize()
        except (NotImplementedError, ValueError, TypeError) as e:
            # e.g. C MuJoCo's host callbacks, which jax.export cannot serialise: mark it, trace as usual
            try:
                os.makedirs(where, exist_ok=True)
                with open(never, "w") as f:
                    f.write(f"{type(e).__name__}: {e}\n")
            except OSError:
                pass
            return traced()
        try:
            os.makedirs(where, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=where, suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            os.replace(tmp, path)  # atomic: a concurrent run reads the old file or the new one
        except OSError as e:
            log(f"warning: could not save the exported chunk in {where} ({e})")
            how = "traced"
    compiled = jax.jit(exported.call, donate_argnums=0).lower(leaves, fns.hyper).compile()

    def run(learner, hyper):
        out, info = compiled(jax.tree.leaves(learner), hyper)
        return jax.tree.unflatten(treedef, out), info

    return run, how
