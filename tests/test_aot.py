"""The exported chunk (gcil_jax/aot.py) against the traced one, and its cache key."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from conftest import tiny
from gcil_jax import aot
from gcil_jax import train as tr


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _same(a, b):
    for x, y in zip(_leaves(a), _leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_exported_chunk_is_the_traced_one_and_is_loaded_the_second_time(env, demos, tmp_path, monkeypatch):
    monkeypatch.setattr(aot, "folder", lambda: str(tmp_path))
    cfg = tiny(algo="goalgail", seeds=2, devices=2)
    fns = tr.make_train(cfg, env, demos)
    ref, ref_info = fns.chunk_fn(fns.init(jnp.arange(2)), fns.hyper)
    ref, ref_info = fns.chunk_fn(ref, fns.hyper)  # two chunks

    run, how = aot.chunk(fns, cfg, fns.init(jnp.arange(2)), demos)
    assert how == "exported" and len(list(tmp_path.glob("*.jaxexport"))) == 1
    before = tr.TRACE_COUNT["chunk"]
    fns2 = tr.make_train(cfg, env, demos)  # a new process would build these again
    L = fns2.init(jnp.arange(2))
    run2, how2 = aot.chunk(fns2, cfg, L, demos)
    assert how2 == "loaded" and tr.TRACE_COUNT["chunk"] == before  # not traced again
    for r in (run, run2):
        L, info = r(fns2.init(jnp.arange(2)), fns2.hyper)
        L, info = r(L, fns2.hyper)
        _same(L, ref)  # bitwise: the same program
        _same(info, ref_info)
        assert jax.tree.structure(L) == jax.tree.structure(ref)


def test_another_seed_loads_the_program_and_computes_its_own_traced_run(env, tmp_path, monkeypatch):
    from gcil_jax import runs

    monkeypatch.setattr(aot, "folder", lambda: str(tmp_path))
    cfg = tiny(algo="goalgail", seeds=1)  # built-in demos drawn per seed, in init
    _, demos0, fns0 = runs.build(cfg, env)
    assert demos0 is None
    _, how = aot.chunk(fns0, cfg, fns0.init(runs.seed_ids(cfg)), demos0)
    assert how == "exported"
    other = dataclasses.replace(cfg, seed=3)
    _, demos3, fns3 = runs.build(other, env)
    ref, ref_info = fns3.chunk_fn(fns3.init(runs.seed_ids(other)), fns3.hyper)
    run, how = aot.chunk(fns3, other, fns3.init(runs.seed_ids(other)), demos3)
    assert how == "loaded"
    L, info = run(fns3.init(runs.seed_ids(other)), fns3.hyper)
    _same(L, ref)  # bitwise: seed 3's own run, through seed 0's exported program
    _same(info, ref_info)
    assert not np.array_equal(np.asarray(L.key), np.asarray(fns0.init(runs.seed_ids(cfg)).key))


def test_the_key_follows_what_the_program_is_built_from(env, demos, tmp_path, monkeypatch):
    cfg = tiny(algo="goalgail", seeds=1)
    fns = tr.make_train(cfg, env, demos)
    leaves = jax.tree.leaves(fns.init(jnp.arange(1)))
    k = aot.key(cfg, leaves, fns.hyper, demos)
    assert aot.key(cfg, leaves, fns.hyper, demos) == k
    # per-row values are arguments: a sweep's points share the program
    assert aot.key(dataclasses.replace(cfg, delta=0.7, actor_lr=3e-4), leaves, fns.hyper, demos) == k
    assert aot.key(dataclasses.replace(cfg, seed=7, demo_seed=3), leaves, fns.hyper, demos) == k  # seeds share it
    assert aot.key(dataclasses.replace(cfg, updates_per_cycle=5), leaves, fns.hyper, demos) != k
    assert cfg.gp_weight > 0 and aot.key(dataclasses.replace(cfg, gp_weight=0.0), leaves, fns.hyper, demos) != k  # another program
    other = jax.tree.map(lambda x: x + 1 if x.dtype == np.float32 else x, demos)
    assert aot.key(cfg, leaves, fns.hyper, other) != k
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    assert aot.key(cfg, leaves, fns.hyper, demos) != k


def test_a_damaged_file_is_replaced_and_no_folder_means_tracing(env, demos, tmp_path, monkeypatch):
    cfg = tiny(algo="her", seeds=1)
    fns = tr.make_train(cfg, env, None)
    L = fns.init(jnp.arange(1))
    monkeypatch.setattr(aot, "folder", lambda: str(tmp_path))
    path = tmp_path / (aot.key(cfg, jax.tree.leaves(L), fns.hyper) + ".jaxexport")
    path.write_bytes(b"not an exported program")
    msgs = []
    _, how = aot.chunk(fns, cfg, L, None, msgs.append)
    assert how == "exported" and "ignoring the exported chunk" in msgs[0]
    _, how = aot.chunk(fns, cfg, fns.init(jnp.arange(1)))
    assert how == "loaded"
    monkeypatch.setattr(aot, "folder", lambda: None)
    _, how = aot.chunk(fns, cfg, fns.init(jnp.arange(1)))
    assert how == "traced"


def test_a_program_with_host_callbacks_is_traced_and_not_tried_again(tmp_path, monkeypatch):
    from types import SimpleNamespace

    monkeypatch.setattr(aot, "folder", lambda: str(tmp_path))
    sin = lambda x: jax.pure_callback(np.sin, jax.ShapeDtypeStruct(x.shape, x.dtype), x)  # noqa: E731  (as C MuJoCo steps)
    fns = SimpleNamespace(chunk_fn=jax.jit(lambda L, h: ({"a": sin(L["a"]) + h["delta"]}, {}), donate_argnums=0),
                          hyper={"delta": np.zeros(1, np.float32)})
    run, how = aot.chunk(fns, tiny(), {"a": jnp.ones(3)})
    assert how == "traced" and len(list(tmp_path.glob("*.traced"))) == 1
    np.testing.assert_allclose(np.asarray(run({"a": jnp.ones(3)}, fns.hyper)[0]["a"]), np.sin(1.0), rtol=1e-6)

    def no_export(*a, **k):
        raise AssertionError("tried to export again")

    monkeypatch.setattr(jax.export, "export", no_export)
    assert aot.chunk(fns, tiny(), {"a": jnp.ones(3)})[1] == "traced"


def test_the_folder_sits_beside_the_compilation_cache_and_can_be_turned_off(monkeypatch):
    import os

    monkeypatch.setenv(aot.OFF_ENV, "1")
    assert aot.folder() == os.path.join(jax.config.jax_compilation_cache_dir, aot.FOLDER)
    monkeypatch.setenv(aot.OFF_ENV, "0")  # the suite's default (conftest)
    assert aot.folder() is None
