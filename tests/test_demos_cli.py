"""Demo files: round trip and validation errors; the CLI's one-line errors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from gcil_jax import demos as dm
from gcil_jax.cli import main


@pytest.fixture(scope="module")
def good(tmp_path_factory, env, demos):
    path = tmp_path_factory.mktemp("demos") / "good.npz"
    dm.save(str(path), env, demos)
    return path


def test_round_trip(good, env, demos):
    eps, has_actions = dm.load(str(good), env)
    assert has_actions
    for a, b in zip(eps, demos):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b))
    # the demos reach their goals at their recorded lengths
    ag = np.asarray(eps.ag)[np.arange(20), np.asarray(eps.length)]
    assert np.asarray(env.is_success(ag, eps.goal)).all()


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    with open(dst, "wb") as f:
        np.savez(f, **d)
    return str(dst)


@pytest.mark.parametrize("changes, match", [
    (dict(states=None), "lacks key 'states'"),
    (dict(env=np.asarray("block_pusher")), "is for env 'block_pusher'"),
    (dict(version=np.asarray(7)), "version 7"),
    (dict(version=np.asarray([1, 2])), "'version' must be one integer"),
    (dict(version=np.asarray("abc")), "'version' must be one integer"),
    (dict(states=np.zeros((20, 10, 2), np.float32)), "'states' has shape"),
    (dict(goals=np.zeros((20, 3), np.float32)), "'goals' has shape"),
    (dict(lengths=np.full(20, 0)), "'lengths' must lie in"),
    (dict(lengths=np.full(20, 5.0)), "'lengths' must be 20 integers"),
    (dict(actions=np.zeros((20, 300, 3), np.float32)), "'actions' has shape"),
    (dict(states=np.full((20, 301, 2), np.nan, np.float32)), "NaN or inf"),
    (dict(goals=np.zeros((20, 2), np.int64)), "must be floating point"),
    (dict(actions=None), "no 'actions'"),
])
def test_validation_errors(good, tmp_path, env, changes, match):
    bad = _rewrite(good, tmp_path / "bad.npz", **changes)
    with pytest.raises(dm.DemoFileError, match=match):
        dm.load(bad, env)


def test_non_finite_values_are_checked_up_to_each_demo_length(good, tmp_path, env):
    """NaN inside a demo (states to step L, actions to L-1, goals) is refused; in the padding it loads."""
    with np.load(good) as z:
        states, actions, goals, lengths = z["states"], z["actions"], z["goals"], z["lengths"]
    i = int(np.argmin(lengths))
    L = int(lengths[i])
    assert L + 1 < states.shape[1]  # the shortest demo has padding after it

    def with_nan(arr, t):
        out = arr.copy()
        out[i, t] = np.nan
        return out

    for key, arr, t, ok in (("states", states, L, False), ("states", states, L + 1, True),
                            ("actions", actions, L - 1, False), ("actions", actions, L, True)):
        path = _rewrite(good, tmp_path / f"{key}{t}.npz", **{key: with_nan(arr, t)})
        if ok:
            eps, _ = dm.load(path, env)
            assert int(eps.length[i]) == L
        else:
            with pytest.raises(dm.DemoFileError, match=f"{key!r} contains NaN"):
                dm.load(path, env)
    bad_goals = goals.copy()
    bad_goals[i, 0] = np.inf
    with pytest.raises(dm.DemoFileError, match="'goals' contains NaN or inf"):
        dm.load(_rewrite(good, tmp_path / "g.npz", goals=bad_goals), env)
    with pytest.raises(dm.DemoFileError, match="must lie in"):
        dm.load(_rewrite(good, tmp_path / "long.npz", lengths=np.full_like(lengths, states.shape[1])), env)


def test_state_only_file_loads_when_actions_not_required(good, tmp_path, env):
    path = _rewrite(good, tmp_path / "so.npz", actions=None)
    eps, has_actions = dm.load(path, env, require_actions=False)
    assert not has_actions and eps.obs.shape == (20, 301, 2)


def test_unreadable_files(tmp_path, env):
    with pytest.raises(dm.DemoFileError, match="does not exist"):
        dm.load(str(tmp_path / "nope.npz"), env)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(dm.DemoFileError, match="is not an .npz archive"):
        dm.load(str(junk), env)
    pickled = tmp_path / "obj.npz"
    with open(pickled, "wb") as f:
        np.savez(f, states=np.array([{"a": 1}], dtype=object), goals=np.zeros(2), lengths=np.ones(1, int), env="four_rooms")
    with pytest.raises(dm.DemoFileError, match="holds Python objects, which are never unpickled"):
        dm.load(str(pickled), env)


def test_cli_demos_writes_a_valid_file(tmp_path, env, capsys):
    out = tmp_path / "d.npz"
    assert main(["demos", "--env", "four_rooms", "--n", "5", "--out", str(out)]) == 0
    assert "success 1.00" in capsys.readouterr().out
    eps, _ = dm.load(str(out), env)
    assert eps.obs.shape[0] == 5
    # the wall model is the trainer's default (slide) unless asked; files of one do not load into the other
    from gcil_jax.envs.four_rooms import FourRooms

    assert env.walls == "slide" == FourRooms().walls
    refuse = tmp_path / "refuse.npz"
    assert main(["demos", "--env", "four_rooms", "--n", "5", "--walls", "refuse", "--out", str(refuse)]) == 0
    with pytest.raises(dm.DemoFileError, match="version 1, this is version 2 \\(four_rooms: version 1 = --walls refuse"):
        dm.load(str(refuse), env)
    assert dm.load(str(refuse), FourRooms(walls="refuse"))[0].obs.shape[0] == 5


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "gcil_jax.cli", *args], capture_output=True, text=True, timeout=120)


def test_cli_errors_are_one_line(tmp_path):
    r = _cli("train", "--algo", "nope")
    assert r.returncode == 2 and "invalid choice" in r.stderr and "Traceback" not in r.stderr
    r = _cli("train", "--seeds", "0")
    assert r.returncode == 2 and "must be >= 1" in r.stderr
    r = _cli("train", "--sample-window", "-1")
    assert r.returncode == 2 and "must be >= 0" in r.stderr and "Traceback" not in r.stderr
    junk = tmp_path / "junk.npz"
    junk.write_text("x")
    r = _cli("train", "--algo", "bc", "--demos", str(junk), "--out", str(tmp_path / "r"), "--no-progress")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "not an .npz archive" in r.stderr
    r = _cli("eval", str(tmp_path / "missing"))
    assert r.returncode == 1 and "not a run directory" in r.stderr
    r = _cli("train", "--resume", str(tmp_path / "missing"))
    assert r.returncode == 1 and "does not exist" in r.stderr


def test_more_cli_errors_are_one_line(tmp_path, capsys):
    """In-process (no interpreter start-up per case): each bad input exits 1 or 2 with a message."""

    from gcil_jax.config import Config

    for argv, code, msg in ((["bench", "--env", "mars"], 1, "unknown env 'mars'"),
                            (["bench", "--env-steps", "--physics", "foo"], 1, "--physics must list"),
                            (["bench", "--seeds", "0"], 1, "--seeds must be >= 1"),
                            (["bench", "--algo", "nope"], 1, "unknown algo 'nope'"),
                            (["bench", "--env", "four_rooms,block_pusher"], 1, "takes one --env"),
                            (["train", "--env", "mars"], 2, "invalid choice"),
                            (["train", "--total-steps", "0"], 2, "must be in [1, 2000000000]"),
                            (["train", "--devices", "-1"], 2, "devices must be >= 0")):
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse
            rc = e.code
        err = capsys.readouterr().err
        assert rc == code and msg in err and "Traceback" not in err, (argv, rc, err)
    # a run directory with a config but no checkpoint: resume and eval say so
    run_dir = tmp_path / "empty"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(Config(algo="bc", n_demos=2).to_json())
    for argv, msg in ((["train", "--resume", str(run_dir)], "holds no checkpoint"), (["eval", str(run_dir)], "no checkpoint")):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, (argv, err)


def _bad_run_dir(root, name, config=None, metrics=None, checkpoint=False):
    from gcil_jax.config import Config

    d = root / name
    d.mkdir()
    (d / "config.json").write_text(Config(algo="bc", n_demos=2).to_json() if config is None else config)
    if metrics is not None:
        (d / "metrics.jsonl").write_text(metrics)
    if checkpoint:  # a step folder orbax cannot read
        (d / "checkpoints" / "1").mkdir(parents=True)
        (d / "checkpoints" / "1" / "junk").write_text("x")
    return str(d)


def test_damaged_files_and_bad_paths_are_one_line_errors(tmp_path, capsys):
    """Hand-edited or damaged run folders, demo files and output paths: exit 1, one message."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    row = '{"iteration": 1, "env_steps": 10, "coverage": 0.5}\n'
    cases = [
        (["train", "--resume", _bad_run_dir(tmp_path, "list", "[]")], "must be a JSON object"),
        (["eval", _bad_run_dir(tmp_path, "type", '{"seeds": "x"}')], "seeds must be an integer"),
        (["train", "--resume", _bad_run_dir(tmp_path, "hidden", '{"hidden": 5}')], "hidden must be a list of integers"),
        (["train", "--resume", _bad_run_dir(tmp_path, "json", "{bad")], "config.json' is not a gcil-jax config"),
        (["plot", "coverage", _bad_run_dir(tmp_path, "nan", '{"delta": NaN}')], "delta must be a finite number"),
        (["eval", _bad_run_dir(tmp_path, "ckpt", checkpoint=True)], "cannot be read"),
        (["plot", "curve", _bad_run_dir(tmp_path, "rows", metrics='{"a": 1}\n')], "line 1: not a metrics row"),
        (["plot", "curve", _bad_run_dir(tmp_path, "rows2", metrics=row + "1\n")], "line 2: not a metrics row"),
        (["plot", "curve", _bad_run_dir(tmp_path, "ok", metrics=row), "--out", str(tmp_path)], "is a folder"),
        (["train", "--algo", "her", "--demos", str(a_file)], "learns without demonstrations"),
        (["train", "--algo", "her", "--out", str(a_file / "sub")], "which is a file"),
        (["demos", "--n", "2", "--out", str(tmp_path)], "is a folder"),
        (["bench", "--algo", ","], "unknown algo ','"),
        (["bench", "--env-steps", "--out", str(tmp_path / "t.md")], "give the JSON file"),
        (["demos", "--env", "block_pusher", "--walls", "refuse"], "--walls is an option of four_rooms, not of block_pusher"),
        (["demos", "--pusher-dynamics", "light"], "--pusher-dynamics is an option of block_pusher, not of four_rooms"),
        (["demos", "--env", "fetch_pick_and_place", "--stack-goal", "random"],
         "--stack-goal is an option of fetch_stack_two, not of fetch_pick_and_place"),
        (["train", "--algo", "her", "--buffer-episodes", "1000000000", "--out", str(tmp_path / "big")],
         "lower --buffer-episodes"),
        (["bench", "--seeds", ""], "--seeds must list at least one integer"),
        (["experiment", "report", "--root", str(tmp_path / "none")], "no figure summaries"),
    ]
    for argv, msg in cases:
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 1 and msg in err and "Traceback" not in err and err.strip().count("\n") == 0, (argv, rc, err)
    assert not (tmp_path / "docs").exists()


def test_help_explains_every_flag():
    r = _cli("train", "--help")
    assert r.returncode == 0
    for flag in ("--env", "--algo", "--seeds", "--demos", "--total-steps", "--out", "--resume", "--recipe", "--config", "--print-config",
                 "--q-filter", "--no-expert-relabel", "--eval-noise", "--tensorboard"):
        assert flag in r.stdout
    import tomllib
    from pathlib import Path

    with open(Path(__file__).parents[1] / "pyproject.toml", "rb") as f:
        version = tomllib.load(f)["project"]["version"]
    r = _cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"gcil-jax {version}"


def test_cli_train_writes_run_dir_and_eval_restores_it(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["train", "--algo", "bc_her", "--hidden", "16,16", "--n-envs", "2", "--updates-per-cycle", "2",
               "--cycles-per-chunk", "1", "--chunks-per-iter", "2", "--batch-size", "16", "--expert-batch-size", "8",
               "--n-demos", "3", "--total-steps", "2400", "--out", str(out), "--tensorboard", "--no-progress",
               "--buffer-episodes", "8", "--lr-decay", "none"])  # constant rates: the runs below share its compile
    assert rc == 0
    for name in ("config.json", "metrics.csv", "metrics.jsonl", "coverage.png", "checkpoints"):
        assert (out / name).exists(), name
    assert any(p.name.startswith("events.out.tfevents") for p in (out / "tb").iterdir())
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    for col in ("env_steps", "updates", "coverage", "coverage_seed0", "critic_loss", "bc_loss",
                "wall_time", "env_steps_per_s", "updates_per_s"):
        assert col in header
    logged = capsys.readouterr().out
    assert "8 episodes x 300 steps per seed, " in logged and "; never full in this run" in logged  # 8 x 300: the run
    from gcil_jax.driver import buffer_fill_note

    assert buffer_fill_note(8, 300, 2400) == "never full in this run"
    assert buffer_fill_note(3333, 300, 2_400_000) == "full at 999,900 of the run's 2,400,000 env steps, then the oldest episodes go"
    assert main(["eval", str(out), "--checkpoint", "latest"]) == 0
    import json

    res = json.loads(capsys.readouterr().out)
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert res["env_steps"] == 2400 and abs(res["coverage"] - rows[-1]["coverage"]) < 1e-6
    assert main(["eval", str(out)]) == 0  # the default: the best iteration's step
    res = json.loads(capsys.readouterr().out)
    assert abs(res["coverage"] - max(r["coverage"] for r in rows)) < 1e-6 and "best" in res["checkpoint"]
    # the probe's rollouts are the evaluation's: its per-room coverages add up to the last row's coverage
    from gcil_jax.envs.four_rooms import REGION_NAMES, region_of, FREE_CENTRES
    from gcil_jax.experiments.probe import probe

    pr = probe(str(out), checkpoint="latest")
    counts = np.bincount(region_of(FREE_CENTRES), minlength=len(REGION_NAMES))
    total = sum(n * pr[f"coverage {name}"] for n, name in zip(counts, REGION_NAMES)) / counts.sum()
    assert abs(pr["success"] - rows[-1]["coverage"]) < 1e-6 and abs(total - pr["success"]) < 1e-6
    # the same --out again: refused in one line, the run left as it was; --overwrite starts afresh
    args = ["train", "--algo", "bc_her", "--hidden", "16,16", "--n-envs", "2", "--updates-per-cycle", "2",
            "--cycles-per-chunk", "1", "--chunks-per-iter", "2", "--batch-size", "16", "--expert-batch-size", "8",
            "--n-demos", "3", "--out", str(out), "--no-progress", "--buffer-episodes", "8", "--lr-decay", "none"]
    cfg_text = (out / "config.json").read_text()
    assert main(args + ["--total-steps", "1200"]) == 1
    err = capsys.readouterr().err
    assert "already holds a run" in err and "--overwrite" in err and "Traceback" not in err
    assert (out / "config.json").read_text() == cfg_text
    # --overwrite with a demo file that turns out bad: refused before anything is deleted
    (tmp_path / "bad.npz").write_bytes(b"not a demo file")
    ckpts = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert main(args + ["--total-steps", "1200", "--overwrite", "--demos", str(tmp_path / "bad.npz")]) == 1
    assert "Traceback" not in capsys.readouterr().err
    assert (out / "config.json").read_text() == cfg_text
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ckpts
    assert main(args + ["--total-steps", "1200", "--overwrite"]) == 0
    rows = (out / "metrics.jsonl").read_text().splitlines()
    assert len(rows) == 1 and json.loads(rows[0])["env_steps"] == 1200


def test_cli_suboptimal_demos_and_plots(tmp_path, capsys):
    out = tmp_path / "noisy.npz"
    assert main(["demos", "--n", "4", "--out", str(out), "--suboptimal", "--state-only"]) == 0
    assert "eps 0.4, sigma 1.5" in capsys.readouterr().out
    with np.load(out, allow_pickle=False) as z:
        assert "actions" not in z.files
    run_dir = tmp_path / "run"
    assert main(["train", "--algo", "goalgail", "--demos", str(out), "--hidden", "16,16", "--n-envs", "2",
                 "--updates-per-cycle", "2", "--disc-updates-per-cycle", "2", "--cycles-per-chunk", "1",
                 "--chunks-per-iter", "1", "--total-steps", "600", "--out", str(run_dir), "--no-progress",
                 "--buffer-episodes", "8"]) == 0
    for what in ("coverage", "disc", "curve"):
        capsys.readouterr()
        assert main(["plot", what, str(run_dir)]) == 0
        png = capsys.readouterr().out.split("wrote ")[-1].strip()
        with open(png, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", "disc", str(run_dir), "--seed-index", "0", "--goal", "1,1"]) == 0

    # runs a plot cannot draw: one line each, refused from config.json alone (no checkpoint needed)
    cfg = json.loads((run_dir / "config.json").read_text())
    for name, edit in (("her", {"algo": "her"}), ("bp", {"env": "block_pusher"}), ("two", {"seeds": 2})):
        d = tmp_path / name
        d.mkdir()
        (d / "config.json").write_text(json.dumps({**cfg, **edit}))
        (d / "metrics.jsonl").write_text("")
    cases = [(["disc", run_dir, "--seed-index", "1"], "--seed-index must be 0"),
             (["coverage", run_dir, "--seed-index", "-1"], "--seed-index must be 0"),
             (["coverage", tmp_path / "two", "--seed-index", "2"], "--seed-index must be in [0, 1]"),
             (["disc", tmp_path / "her"], "(her) has no discriminator"),
             (["coverage", tmp_path / "bp"], "four_rooms only"),
             (["curve", tmp_path / "her"], "metrics.jsonl is empty"),
             (["curve", tmp_path], "no metrics.jsonl"),
             (["coverage", tmp_path], "is not a run directory")]
    for args, msg in cases:
        capsys.readouterr()
        assert main(["plot"] + [str(x) for x in args]) == 1, args
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err and err.count("\n") == 1, (args, err)


def test_cli_bench_prints_a_table(capsys):
    from gcil_jax import bench
    from gcil_jax.config import Config

    rows = bench.run_bench(Config(algo="her", hidden=(16, 16), n_envs=2, updates_per_cycle=2, cycles_per_chunk=1,
                                  buffer_episodes=8), [2], repeats=1)
    assert [r["seeds"] for r in rows] == [2]
    for r in rows:
        assert r["compile_s"] > 0 and r["updates_per_s"] > 0 and r["env_steps_per_s"] > 0
        assert r["gflops"] > 0 and r["peak_gflops"] > 0 and r["peak_frac"] > 0
        assert r["mem_mib"] > 0 and r["rss_peak_mib"] > 0
    table = bench.markdown(rows)
    assert table.count("\n") == 2 and "updates_per_s" in table and "peak_frac" in table  # header, rule, one row


def test_cli_env_steps_bench_writes_json_and_markdown(tmp_path, capsys):
    out = tmp_path / "new" / "env.json"  # the folder does not exist yet
    assert main(["bench", "--env-steps", "--env", "four_rooms", "--n-envs", "1,2", "--repeats", "1",
                 "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["env"], r["n_envs"]) for r in rows] == [("four_rooms", 1), ("four_rooms", 2)]
    assert all(r["env_steps_per_s"] > 0 for r in rows)
    md = (tmp_path / "new" / "env.md").read_text()
    assert md.count("| four_rooms | jnp |") == 2


@pytest.mark.parametrize("n", [3, 4, 5])
def test_generate_lengths_match_a_numpy_oracle(env, n):
    """Batch sizes around 4 once crashed XLA-CPU's compiler; lengths are the first success + 1."""
    eps = dm.generate(env, n, seed=1, eps=0.4, sigma=1.5)
    obs, goal, length = np.asarray(eps.obs), np.asarray(eps.goal), np.asarray(eps.length)
    for i in range(n):
        d = np.linalg.norm(obs[i, 1:] - goal[i], axis=-1) < 1.0
        assert length[i] == (np.argmax(d) + 1 if d.any() else env.horizon)


def test_full_episodes_keep_the_continuation_after_the_first_success(env, demos):
    import dataclasses

    from gcil_jax.cli import _train_config, parser
    from gcil_jax.driver import load_demos

    cfg = _train_config(parser().parse_args(["train", "--full-episodes", "--n-demos", "20"]))
    assert cfg.full_episodes and not _train_config(parser().parse_args(["train"])).full_episodes
    full = load_demos(cfg, env)
    cut = load_demos(dataclasses.replace(cfg, full_episodes=False), env)
    assert np.all(np.asarray(full.length) == env.horizon) and np.all(np.asarray(cut.length) < env.horizon)
    # the same rollouts: the cut demos are a prefix of the full ones, which go on past the goal
    np.testing.assert_allclose(np.asarray(full.obs), np.asarray(cut.obs))
    np.testing.assert_allclose(np.asarray(cut.obs), np.asarray(demos.obs))
    after = np.asarray(full.ag)[np.arange(20), np.asarray(cut.length) + 1]
    assert np.asarray(env.is_success(after, full.goal)).mean() > 0.5  # the expert stays near its goal
    # --sample-window caps what is sampled, cut or full, and leaves the rollouts themselves alone
    w = int(np.median(np.asarray(cut.length)))
    capped = load_demos(dataclasses.replace(cfg, full_episodes=False, sample_window=w), env)
    np.testing.assert_array_equal(np.asarray(capped.length), np.minimum(np.asarray(cut.length), w))
    assert (np.asarray(capped.length) < np.asarray(cut.length)).any()
    full_w = load_demos(dataclasses.replace(cfg, sample_window=w), env)
    assert np.all(np.asarray(full_w.length) == w)
    np.testing.assert_allclose(np.asarray(full_w.obs), np.asarray(full.obs))
    assert _train_config(parser().parse_args(["train", "--sample-window", "50"])).sample_window == 50


def test_failures_at_rest_on_made_up_episodes():
    """The probe's account of failed Four Rooms episodes, on three made-up ones: one walking away,
    one standing still, one flipping between two points with full actions."""
    from gcil_jax.experiments.probe import failures_at_rest

    t = np.arange(101, dtype=np.float32)
    walk = np.stack([0.1 * t, 0 * t], -1)
    stand = np.stack([0 * t + 3.0, 0 * t], -1)
    flip = np.stack([(t % 2) * 0.2, 0 * t], -1)
    pos = np.stack([walk, stand, flip, stand])
    act = np.zeros((4, 100, 2), np.float32)
    act[0, :, 0] = 0.5
    act[2, :, 0] = np.where(np.arange(100) % 2 == 0, 1.0, -1.0)
    goal = np.array([[0.0, 5.0], [0.0, 5.0], [0.0, 5.0], [3.0, 0.0]], np.float32)
    res = failures_at_rest(pos, act, goal, np.array([False, False, False, True]))
    assert res["failures"] == 3
    assert abs(res["failures_at_rest_share"] - 2 / 3) < 1e-6 and abs(res["failures_pushing_share"] - 1 / 3) < 1e-6
    assert abs(res["failures_final_goal_distance_median"] - np.hypot(3.0, 5.0)) < 1e-5
    assert failures_at_rest(pos, act, goal, np.ones(4, bool)) == {"failures": 0}
