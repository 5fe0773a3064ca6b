"""JAX's persistent compilation cache for gcil-jax commands.

A run's compiled programs (the chunk, the initialiser, the evaluation) are written to a
per-user folder and read back by the next run of the same shapes, config and jax version,
which then starts without recompiling.  The ``gcil-jax`` command turns it on; a library user
calls :func:`enable`.  Where it goes, in order: an explicit ``path``, ``$GCIL_JAX_CACHE_DIR``,
``$XDG_CACHE_HOME/gcil-jax/xla``, ``~/.cache/gcil-jax/xla``.  ``GCIL_JAX_COMPILE_CACHE=0`` (or
``gcil-jax --no-compile-cache``) turns it off; a cache directory already configured in jax
(``JAX_COMPILATION_CACHE_DIR``, ``jax.config``) is left as it is.
"""
from __future__ import annotations

import os

OFF_ENV = "GCIL_JAX_COMPILE_CACHE"
DIR_ENV = "GCIL_JAX_CACHE_DIR"
MAX_BYTES = 2 << 30  # least recently used entries are dropped past 2 GiB
MIN_COMPILE_S = 0.2  # programs that compile faster than this are not worth a file


def default_dir() -> str:
    if os.environ.get(DIR_ENV):
        return os.environ[DIR_ENV]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "gcil-jax", "xla")


def disabled_by_env() -> bool:
    return os.environ.get(OFF_ENV, "").strip().lower() in ("0", "false", "no", "off")


def enable(path: str | None = None) -> str | None:
    """Turn the cache on (see the module docstring); returns the folder in use, None when it is
    off or the folder cannot be created (the run then compiles as without a cache)."""
    import jax

    configured = jax.config.jax_compilation_cache_dir
    if configured:
        return configured
    if path is None and disabled_by_env():
        return None
    path = os.path.abspath(path or default_dir())
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return path
