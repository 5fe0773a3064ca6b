"""The policy API (load, act, export) and self-contained run directories, on one tiny run
trained from a demo file (with ``--goal-input relative`` and ``--fourier 2``: the widest policy input)."""
import json
import os
import shutil

import jax
import numpy as np
import pytest

from conftest import tiny
from gcil_jax import demos as dm
from gcil_jax.rundir import file_sha256

CFG = tiny(algo="goalgail", seeds=2, goal_input="relative", fourier=2)


@pytest.fixture(scope="module")
def run_from_file(tmp_path_factory, env):
    """A two-iteration goalGAIL run trained from ``src/d.npz``, named relative to ``src``."""
    from gcil_jax.driver import run

    root = tmp_path_factory.mktemp("policy")
    src = root / "src"
    src.mkdir()
    dm.save(str(src / "d.npz"), env, dm.generate(env, 4, seed=3))
    cwd = os.getcwd()
    os.chdir(src)
    try:
        import dataclasses

        res = run(dataclasses.replace(CFG, demos="d.npz"), str(root / "run"), progress=False, plot=False,
                  log=lambda s: None)
    finally:
        os.chdir(cwd)
    return root, res


def _inputs(env, n, seed=0):
    b = env.bounds()
    r = np.random.default_rng(seed)
    obs = r.uniform(b["obs"][0], b["obs"][1], (n, env.obs_dim)).astype(np.float32)
    goal = r.uniform(b["goal"][0], b["goal"][1], (n, env.goal_dim)).astype(np.float32)
    return obs, goal


def test_loaded_policy_equals_the_training_time_policy(run_from_file, env):
    from gcil_jax.learner import act, make_model
    from gcil_jax.policy import load_policy

    root, res = run_from_file
    nets = make_model(CFG, env).nets
    obs, goal = _inputs(env, 9)
    for i in range(CFG.seeds):
        pi = load_policy(str(root / "run"), checkpoint="latest", seed_index=i)
        assert pi.info["step"] == 4 and pi.info["seed"] == CFG.seed + i
        live = np.asarray(act(nets, jax.tree.map(lambda x: x[i], res.learner), obs, goal))
        np.testing.assert_allclose(pi.act(obs, goal), live, atol=1e-6)
        np.testing.assert_allclose(pi.act(obs[0], goal[0]), live[0], atol=1e-6)  # one step, no batch axis
    assert not np.allclose(load_policy(str(root / "run"), "latest", 0).act(obs, goal),
                           load_policy(str(root / "run"), "latest", 1).act(obs, goal))  # two seeds, two policies
    noisy = pi.act(obs, goal, noise=0.5, random_eps=0.3, key=1)
    assert noisy.shape == obs.shape[:1] + (env.act_dim,) and np.abs(noisy).max() <= 1.0
    np.testing.assert_array_equal(noisy, pi.act(obs, goal, noise=0.5, random_eps=0.3, key=1))
    assert not np.allclose(noisy, pi.act(obs, goal))
    with pytest.raises(ValueError, match="needs a key"):
        pi.act(obs, goal, noise=0.1)
    with pytest.raises(ValueError, match=r"obs \[\.\.\., 2\]"):
        pi.act(np.zeros((3, env.obs_dim + 1)), goal[:3])
    with pytest.raises(ValueError, match="indices 0..1"):
        load_policy(str(root / "run"), seed_index=2)


def test_exported_policy_equals_the_live_one(run_from_file, env, tmp_path, capsys):
    from gcil_jax.cli import main
    from gcil_jax.policy import load_exported, load_policy

    root, _ = run_from_file
    out = tmp_path / "pi.jaxexport"
    assert main(["export", str(root / "run"), "--out", str(out), "--seed-index", "1", "--no-compile-cache"]) == 0
    assert "seed 1" in capsys.readouterr().out
    live = load_policy(str(root / "run"), seed_index=1)
    fn = jax.export.deserialize(bytearray(out.read_bytes())).call  # jax alone
    for n in (1, 7):
        obs, goal = _inputs(env, n, seed=n)
        np.testing.assert_allclose(np.asarray(fn(obs, goal)), live.act(obs, goal), atol=1e-6)
    np.testing.assert_allclose(np.asarray(load_exported(str(out))(obs, goal)), live.act(obs, goal), atol=1e-6)
    (tmp_path / "junk").write_bytes(b"not an export")
    with pytest.raises(ValueError, match="not a jax.export file"):
        load_exported(str(tmp_path / "junk"))
    assert main(["export", str(tmp_path), "--no-compile-cache"]) == 1
    assert capsys.readouterr().err.count("\n") == 1


def test_a_run_needs_neither_its_demo_file_nor_its_folder(run_from_file, tmp_path, monkeypatch):
    from gcil_jax.driver import run
    from gcil_jax.rundir import load_run_config
    from gcil_jax.runs import evaluate_run

    root, res = run_from_file
    src_hash = file_sha256(str(root / "src" / "d.npz"))
    info = json.loads((root / "run" / "run.json").read_text())
    assert info["demos"] == {"source": str(root / "src" / "d.npz"), "stored": "demos.npz", "sha256": src_hash}
    start = info["started"]
    assert start["versions"]["jax"] == jax.__version__ and start["devices"]["platform"] == "cpu"
    assert start["devices"]["count"] == 2 and start["command"] and info["resumes"] == []
    assert json.loads((root / "run" / "config.json").read_text())["demos"] == "demos.npz"
    # move the run away, delete the original demo file, evaluate and resume from elsewhere
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(root / "run", moved)
    monkeypatch.chdir(tmp_path)
    os.rename(root / "src" / "d.npz", root / "src" / "d.npz.away")
    try:
        assert load_run_config(str(moved)).demos == str(moved / "demos.npz")
        ev = evaluate_run(str(moved), checkpoint="latest", log=lambda s: None)
        assert ev["coverage"] == pytest.approx(res.rows[-1]["coverage"], abs=1e-6)
        again = run(load_run_config(str(moved), rebuild=True), str(moved), resume=True, progress=False, plot=False,
                    log=lambda s: None)
    finally:
        os.rename(root / "src" / "d.npz.away", root / "src" / "d.npz")
    assert [r["coverage"] for r in again.rows] == [r["coverage"] for r in res.rows]
    info = json.loads((moved / "run.json").read_text())
    assert len(info["resumes"]) == 1 and info["started"] == start
    assert file_sha256(str(moved / "demos.npz")) == src_hash


def test_render_writes_a_video_with_one_frame_per_step(run_from_file, tmp_path, capsys):
    import imageio.v2 as imageio
    from PIL import Image

    from gcil_jax.cli import main

    root, _ = run_from_file
    run = str(root / "run")
    gif, mp4 = tmp_path / "pi.gif", tmp_path / "pi.mp4"
    # a goal at the start is reached at step 0 (1 frame + 12 held); a far one runs the horizon
    args = ["--goal", "0,0", "--goal=-18,-18", "--size", "64x48", "--checkpoint", "latest", "--no-compile-cache"]
    assert main(["render", run, "--out", str(mp4), *args]) == 0
    out = capsys.readouterr().out
    assert "2 episodes" in out
    n = int(out.split(": ")[1].split(" frames")[0])
    reader = imageio.get_reader(str(mp4))
    assert reader.count_frames() == n and reader.get_data(0).shape == (48, 64, 3)
    reader.close()
    assert main(["render", run, "--out", str(gif), *args]) == 0
    capsys.readouterr()
    im = Image.open(gif)  # Pillow merges repeated frames into longer ones: count the time instead
    total = 0
    for i in range(im.n_frames):
        im.seek(i)
        total += im.info["duration"]
    assert total == n * 40 and im.size == (64, 48)
    from gcil_jax.policy import load_policy
    from gcil_jax.video import rollout_frames

    frames, eps = rollout_frames(load_policy(run, "latest"), np.array([[0, 0], [-18, -18]], np.float32), 64, 48)
    assert eps[0] == {"goal": [0.0, 0.0], "steps": 0, "success": True}  # the start is within reach of (0, 0)
    assert 1 <= eps[1]["steps"] <= 300 and len(frames) == n == sum(e["steps"] + 1 + 12 for e in eps)
    for bad, what in ((["--goal", "1"], "2 comma-separated"), (["--out", str(tmp_path / "x.avi")], ".gif or .mp4"),
                      (["--size", "big"], "WIDTHxHEIGHT")):
        assert main(["render", run, *bad, "--no-compile-cache"]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and what in err, err


def test_wandb_offline_mirrors_the_metrics_rows(tmp_path, monkeypatch):
    """An offline W&B run (no network) gets every metrics row; a resume continues the same W&B run."""
    from gcil_jax.driver import run

    monkeypatch.setenv("WANDB_SILENT", "true")
    out = tmp_path / "run"
    cfg = tiny(algo="her", seeds=2)  # the resume tests' program (one persistent-cache entry)
    res = run(cfg, str(out), max_iters=1, wandb="offline", progress=False, plot=False, log=lambda s: None)
    run_id = (out / "wandb" / "gcil_run_id").read_text()
    runs = sorted((out / "wandb").glob(f"offline-run-*-{run_id}"))
    assert len(runs) == 1
    data = (runs[0] / f"run-{run_id}.wandb").read_bytes()
    for key in ("coverage", "critic_loss", "env_steps_per_s"):
        assert key.encode() in data, key
    run(cfg, str(out), resume=True, wandb="offline", progress=False, plot=False, log=lambda s: None)
    assert (out / "wandb" / "gcil_run_id").read_text() == run_id
    assert len(list((out / "wandb").glob(f"offline-run-*-{run_id}"))) >= 1 and res.rows
    with pytest.raises(ValueError, match="offline or online"):
        run(cfg, str(tmp_path / "x"), wandb="yes", progress=False, plot=False, log=lambda s: None)
