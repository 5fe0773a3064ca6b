import dataclasses
import os
import tempfile

os.environ.setdefault("JAX_NUM_CPU_DEVICES", "2")  # the split-seed tests need two CPU devices, even on one core
import gcil_jax  # noqa: F401  (sets XLA_FLAGS before jax is imported)
import jax
import pytest

# Many tests compile the same tiny programs: share compiled executables through JAX's
# persistent cache (one fresh directory per test run; subprocesses inherit it).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="gcil-jax-xla-cache-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# Runs trace their chunk as without the exported-program cache (tests/test_aot.py tests that
# one): exported and traced programs would otherwise compile twice where tests mix them.
os.environ.setdefault("GCIL_JAX_EXPORT", "0")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))

from gcil_jax.config import Config

# Tiny networks and short schedules: the suite must stay fast on 2 CPU cores.
TINY = Config(algo="her", hidden=(32, 32), disc_hidden=(32, 32), disc_updates_per_cycle=2, n_envs=2, updates_per_cycle=4, cycles_per_chunk=2, chunks_per_iter=2,
              batch_size=32, expert_batch_size=16, buffer_episodes=40, n_demos=4, recipe="custom", lr_decay="none",
              total_steps=2 * 2 * 2 * 2 * 300)  # two iterations


@pytest.fixture(scope="session")
def tiny_cfg():
    return TINY


@pytest.fixture(scope="session")
def env():
    from gcil_jax import envs

    return envs.make("four_rooms")


@pytest.fixture(scope="session")
def demos(env):
    from gcil_jax import demos as dm

    return dm.generate(env, 20, seed=0)


def tiny(**kw) -> Config:
    return dataclasses.replace(TINY, **kw)


def close_at_scale(a, b):
    """Equal to float rounding, at the array's own scale: batching rows changes the matmuls'
    rounding, and four rooms integrates the positions over 300 steps (measured: at most
    4e-6 of the largest entry after two chunks)."""
    import numpy as np

    np.testing.assert_array_less(np.abs(a - b), 2e-5 * np.max(np.abs(b)) + 1e-6)


def assert_within_bounds(env, eps):
    """Every observation of ``eps`` (the whole horizon) and every goal lies in ``env.bounds()``,
    the box demo files are checked against."""
    import numpy as np

    b = env.bounds()
    for what, x in (("obs", np.asarray(eps.obs)), ("goal", np.asarray(eps.goal))):
        lo, hi = b[what]
        assert x.shape[-1] == lo.shape[0] == hi.shape[0]
        assert (x >= lo).all() and (x <= hi).all(), (what, x.min(axis=tuple(range(x.ndim - 1))), x.max(
            axis=tuple(range(x.ndim - 1))), lo, hi)
