"""The persistent compilation cache the gcil-jax command turns on: where it goes, how it is
turned off, and that a compiled program lands in it (a fresh process each, since jax reads
the cache settings once)."""
import json
import os
import re
import subprocess
import sys

PROBE = """
import json, sys
from gcil_jax import cli
if "--quiet" in sys.argv:
    cli.quiet_xla_log()  # as the gcil-jax command does
import jax, jax.numpy as jnp
from gcil_jax import compile_cache
path = compile_cache.enable()
if path is not None:
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # cache even this tiny program
jax.jit(lambda x: jnp.sin(x) * 2.0).lower(jnp.ones(3)).compile()
print(json.dumps({"path": path, "max": jax.config.jax_compilation_cache_max_size}))
"""


def _probe(tmp_path, *args, stderr=None, **env_vars):
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAX_COMPILATION_CACHE", "GCIL_JAX_C", "TF_CPP_MIN_LOG_LEVEL"))}
    env.update(HOME=str(tmp_path / "home"), XDG_CACHE_HOME="", **env_vars)
    out = subprocess.run([sys.executable, "-c", PROBE, *args], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    if stderr is not None:
        stderr.append(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_default_folder_gets_the_compiled_program(tmp_path):
    res = _probe(tmp_path)
    assert res["path"] == str(tmp_path / "home" / ".cache" / "gcil-jax" / "xla") and res["max"] == 2 << 30
    assert any(n.startswith("jit_") for n in os.listdir(res["path"]))


def test_folder_from_the_environment_and_turned_off(tmp_path):
    chosen = tmp_path / "mine"
    assert _probe(tmp_path, GCIL_JAX_CACHE_DIR=str(chosen))["path"] == str(chosen) and os.listdir(chosen)
    assert _probe(tmp_path, GCIL_JAX_COMPILE_CACHE="0")["path"] is None
    assert not os.path.exists(tmp_path / "home" / ".cache" / "gcil-jax")
    preset = tmp_path / "jax_own"
    assert _probe(tmp_path, JAX_COMPILATION_CACHE_DIR=str(preset))["path"] == str(preset)


def test_a_cache_hit_prints_nothing(tmp_path):
    """The command hides XLA's C++ log: on some CPUs XLA prints an ERROR-level machine-feature
    notice for every executable read back from the cache."""
    _probe(tmp_path, "--quiet")  # writes the program
    err = []
    _probe(tmp_path, "--quiet", stderr=err)  # reads it back
    assert not re.search(r"^[EWIF]\d{4} .*\.cc:\d+\]", err[0], re.M), err[0][-2000:]
