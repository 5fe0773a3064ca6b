"""Demonstrations to and from a local Minari dataset: an offline round trip."""
import dataclasses
import os

import numpy as np
import pytest

from conftest import tiny
from gcil_jax import demos as dm


@pytest.fixture()
def minari_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def test_minari_round_trip_then_train(minari_dir, env, tmp_path, capsys):
    from gcil_jax.cli import main
    from gcil_jax.driver import run

    eps = dm.generate(env, 4, seed=5)
    assert main(["demos", "--env", "four_rooms", "--n", "4", "--seed", "5", "--minari", "gcil_jax/four_rooms/test-v0",
                 "--no-compile-cache"]) == 0
    assert "Minari dataset gcil_jax/four_rooms/test-v0" in capsys.readouterr().out
    assert (minari_dir / "gcil_jax" / "four_rooms" / "test-v0").is_dir()
    back, has_actions = dm.load("minari:gcil_jax/four_rooms/test-v0", env)
    assert has_actions
    L = np.asarray(eps.length)
    np.testing.assert_array_equal(np.asarray(back.length), L)
    np.testing.assert_array_equal(np.asarray(back.goal), np.asarray(eps.goal))
    for i, n in enumerate(L):  # the same arrays up to each episode's end (rows past it are padding)
        np.testing.assert_array_equal(np.asarray(back.obs)[i, : n + 1], np.asarray(eps.obs)[i, : n + 1])
        np.testing.assert_array_equal(np.asarray(back.actions)[i, :n], np.asarray(eps.actions)[i, :n])
    import minari

    ds = minari.load_dataset("gcil_jax/four_rooms/test-v0")
    ep = next(ds.iterate_episodes())
    assert ep.rewards[-1] == 1.0 and ep.terminations[-1] and not ep.truncations[-1]  # a scripted expert reaches its goal
    assert ds.spec.env_spec.id == "gcil_jax/FourRooms-v0" and ds.recover_environment().unwrapped.task.name == "four_rooms"
    # train a few updates from the dataset; the run keeps it as its own demos.npz
    cfg = dataclasses.replace(tiny(algo="goalgail", seeds=2), demos="minari:gcil_jax/four_rooms/test-v0")
    out = tmp_path / "run"
    res = run(cfg, str(out), max_iters=1, progress=False, plot=False, log=lambda s: None)
    assert len(res.rows) == 1 and np.isfinite(res.rows[0]["critic_loss"])
    stored, _ = dm.load(str(out / "demos.npz"), env)
    np.testing.assert_array_equal(np.asarray(stored.obs), np.asarray(back.obs))
    import json

    assert json.loads((out / "run.json").read_text())["demos"]["source"] == "minari:gcil_jax/four_rooms/test-v0"


def test_minari_errors_are_one_line(minari_dir, env, capsys):
    from gcil_jax.cli import main

    with pytest.raises(dm.DemoFileError, match="cannot be loaded"):
        dm.load("minari:gcil_jax/four_rooms/absent-v0", env)
    args = ["demos", "--n", "2", "--minari", "gcil_jax/four_rooms/twice-v0", "--no-compile-cache"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 1  # an existing id is not overwritten
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already exists" in err
    assert main(["demos", "--n", "2", "--minari", "gcil_jax/four_rooms/so-v0", "--state-only", "--no-compile-cache"]) == 1
    assert "hold actions" in capsys.readouterr().err
    from gcil_jax import envs

    with pytest.raises(dm.DemoFileError, match="is for env 'four_rooms', not 'block_pusher'"):
        dm.load("minari:gcil_jax/four_rooms/twice-v0", envs.make("block_pusher"))
    assert os.path.isdir(minari_dir)
