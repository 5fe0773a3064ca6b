"""Faults and bad input on purpose: the run-directory lock, damaged checkpoints and metrics,
refused flags, demo files outside the task, fast --help, and a seeded fuzz of the CLI and of
demo files (never a traceback, never an existing run touched, always one line and exit != 0)."""
import dataclasses
import hashlib
import json
import os
import random
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import tiny
from gcil_jax import checkpoint as ckpt
from gcil_jax.cli import main
from gcil_jax.config import FIELDS, Config, field_kind, flag_name
from gcil_jax.rundir import RunLock, TrainingError


def _call(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse
        rc = e.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def _snapshot(d) -> dict:
    """Every file under ``d`` with its bytes' hash (folders too)."""
    snap = {}
    for root, dirs, files in os.walk(d):
        for n in dirs:
            snap[os.path.relpath(os.path.join(root, n), d)] = "dir"
        for n in files:
            with open(os.path.join(root, n), "rb") as f:
                snap[os.path.relpath(os.path.join(root, n), d)] = hashlib.sha256(f.read()).hexdigest()
    return snap


# ------------------------------------------------------------------ --help without jax
def test_help_imports_neither_jax_nor_mujoco():
    code = ("import sys\nfrom gcil_jax.cli import main\n"
            "for argv in ([], ['train'], ['eval'], ['demos'], ['plot'], ['bench'], ['experiment'], ['compare']):\n"
            "    try:\n        main(argv + ['--help'])\n    except SystemExit as e:\n        assert e.code == 0\n"
            "bad = [m for m in ('jax', 'mujoco', 'orbax', 'flax') if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage: gcil-jax train" in r.stdout


def test_task_names_match_the_registry():
    """The CLI lists tasks from config.TASKS so that --help need not import them."""
    from gcil_jax import envs
    from gcil_jax.config import TASKS
    from gcil_jax.experiments import ENVS

    assert set(TASKS) == set(envs.REGISTRY) and ENVS == TASKS


def test_argparse_errors_are_short(capsys):
    rc, _, err = _call(["train", "--dleta", "3"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "did you mean --delta?" in err and "see gcil-jax train --help" in err
    rc, _, err = _call(["train", "--delta", "5"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "delta must be in [0, 1], got 5.0" in err
    rc, _, err = _call(["eval"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "usage" not in err


# ------------------------------------------------------------------ flags that make no sense
def _fake_run(root, name="run", **cfg):
    """A run folder with a config, two metrics rows and an unreadable checkpoint step."""
    d = root / name
    (d / "checkpoints" / "2").mkdir(parents=True)
    (d / "checkpoints" / "2" / "junk").write_text("x")
    (d / "config.json").write_text(dataclasses.replace(Config(algo="her", recipe="tuned"), **cfg).to_json())
    (d / "metrics.jsonl").write_text("".join(json.dumps({"iteration": i, "env_steps": 10 * i, "updates": i,
                                                         "coverage": 0.1 * i}) + "\n" for i in (1, 2)))
    return d


def test_refused_flags(tmp_path, capsys):
    run = _fake_run(tmp_path)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    before = _snapshot(run)
    for argv, msg in (
            (["train", "--env", "block_pusher", "--walls", "refuse"], "--walls is an option of four_rooms, not of block_pusher"),
            (["train", "--pusher-dynamics", "light"], "--pusher-dynamics is an option of block_pusher, not of four_rooms"),
            (["train", "--physics", "mjx"], "--physics is an option of block_pusher"),
            (["train", "--out", ""], "--out must name a folder"),
            (["train", "--out", str(a_file)], "is a file, not a folder"),
            (["train", "--resume", str(run), "--algo", "bc", "--seeds", "3", "--hidden", "32"],
             ("--algo bc (the run has her)", "--seeds 3 (the run has 1)", "--hidden 32 (the run has 128,128)")),
            (["train", "--resume", str(run), "--recipe", "paper"], "drop --recipe"),
            (["train", "--resume", str(run), "--overwrite"], "drop --overwrite"),
            (["train", "--resume", str(run), "--out", str(tmp_path / "x")], "drop --out"),
            (["train", "--out", str(run)], "already holds a run"),
            (["eval", str(run)], "no intact checkpoint")):
        rc, _, err = _call(argv, capsys)
        assert rc == 1 and err.count("\n") == 1, (argv, rc, err)
        assert all(m in err for m in ((msg,) if isinstance(msg, str) else msg)), (argv, err)
    assert _snapshot(run) == before
    # what a resume may change passes the check (and then finds the unreadable step)
    rc, _, err = _call(["train", "--resume", str(run), "--total-steps", "2400000", "--devices", "1", "--algo", "her"],
                       capsys)
    assert rc == 1 and "cannot be read" in err and err.count("\n") == 1, err


# ------------------------------------------------------------------ the lock
def test_lock_refuses_a_second_writer_and_takes_over_a_dead_ones(tmp_path, capsys):
    d = tmp_path / "run"
    held = RunLock(str(d), log=lambda s: None)
    with pytest.raises(TrainingError, match=f"being written by another gcil-jax process \\(pid {os.getpid()} on"):
        RunLock(str(d), log=lambda s: None)
    # a resume of a run still compiling (no config.json yet) names the writer, not the missing file
    rc, _, err = _call(["train", "--resume", str(d)], capsys)
    assert rc == 1 and f"being written by another gcil-jax process (pid {os.getpid()}" in err, err
    from gcil_jax.driver import run

    with pytest.raises(TrainingError, match="being written"):  # train and resume alike, before anything is built
        run(CFG, str(d), progress=False, plot=False, log=lambda s: None)
    held.release()
    assert not d.exists()  # the lock made the folder; nothing else was written, so it is gone again
    # a lock file left by a killed process (no flock on it any more) is taken over, with a note
    d.mkdir()
    (d / "run.lock").write_text(json.dumps({"pid": 999999, "host": "elsewhere", "since": "2026-01-01 00:00:00"}))
    notes = []
    lock = RunLock(str(d), log=notes.append)
    assert notes == ["note: took over the lock of a run that is gone (pid 999999 on elsewhere, since 2026-01-01 00:00:00)"]
    assert json.loads((d / "run.lock").read_text())["pid"] == os.getpid()
    lock.release()
    assert not (d / "run.lock").exists() and d.exists()


def test_lock_holds_across_processes(tmp_path):
    d = tmp_path / "run"
    code = ("import sys, time\nfrom gcil_jax.rundir import RunLock\nRunLock(sys.argv[1], log=print)\n"
            "print('locked', flush=True)\ntime.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(d)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(TrainingError, match=f"pid {p.pid}"):
            RunLock(str(d), log=lambda s: None)
    finally:
        p.kill()  # as kill -9: no clean-up, the kernel drops the flock
        p.wait()
    notes = []
    RunLock(str(d), log=notes.append).release()
    assert notes and f"pid {p.pid}" in notes[0] and "took over" in notes[0]


# ------------------------------------------------------------------ damaged checkpoints and metrics
CFG = tiny(algo="her", seeds=2)  # test_train's resume test compiles the same chunk (one persistent-cache entry)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny two-iteration run (checkpoint steps 2 and 4)."""
    from gcil_jax.driver import run

    d = tmp_path_factory.mktemp("trained") / "run"
    res = run(CFG, str(d), progress=False, plot=False, log=lambda s: None)
    assert sorted(os.listdir(d / "checkpoints")) == ["2", "4"]
    return d, res


def _damage(step_dir, how, seed=0):
    files = sorted((p for p in step_dir.rglob("*") if p.is_file() and p.name != ckpt.MANIFEST),
                   key=lambda p: -p.stat().st_size)
    f = files[0]
    if how == "truncate":
        with open(f, "r+b") as fh:
            fh.truncate(f.stat().st_size // 3)
    else:  # 64 flipped bytes
        b = bytearray(f.read_bytes())
        r = random.Random(seed)
        for _ in range(64):
            b[r.randrange(len(b))] ^= 0xFF
        f.write_bytes(bytes(b))


@pytest.mark.parametrize("how", ["truncate", "flip"])
def test_a_damaged_checkpoint_falls_back_to_the_intact_one(trained, tmp_path, how):
    from gcil_jax.driver import run
    from gcil_jax.runs import evaluate_run

    src, full = trained
    d = tmp_path / "run"
    shutil.copytree(src, d)
    _damage(d / "checkpoints" / "4", how)
    assert ckpt.verify(str(d / "checkpoints" / "4")) is not None and ckpt.verify(str(d / "checkpoints" / "2")) is None
    if how == "flip":  # a manifest of the wrong shape is damage too, not a crash
        (d / "checkpoints" / "4" / ckpt.MANIFEST).write_text('{"files": {"x": 5}}')
        assert "manifest cannot be read" in ckpt.verify(str(d / "checkpoints" / "4"))
    warnings = []
    res = evaluate_run(str(d), log=warnings.append, checkpoint="latest")
    assert res["step"] == 2 and res["iteration"] == 1
    assert warnings[0].startswith("warning: checkpoint step 4 is damaged: ") and "step 2" in warnings[-1]
    if how == "flip":
        return
    # resume continues from step 2, moves step 4 aside, and redoes iteration 2 exactly
    log = []
    again = run(CFG, str(d), resume=True, progress=False, plot=False, log=log.append)
    assert [m for m in log if "damaged step 4 moved to" in m]
    assert os.listdir(d / "damaged_checkpoints")[0].startswith("4_")
    assert [r["coverage"] for r in again.rows] == [r["coverage"] for r in full.rows]


def test_the_best_checkpoint_is_kept_beside_the_newest_and_is_the_default(tmp_path, capsys):
    from gcil_jax.driver import run
    from gcil_jax.runs import evaluate_run

    d = tmp_path / "run"
    cfg = dataclasses.replace(CFG, total_steps=2 * CFG.total_steps)  # four iterations: steps 2, 4, 6, 8
    res = run(cfg, str(d), progress=False, plot=False, log=lambda s: None)
    cov = [r["coverage"] for r in res.rows]
    steps = [2 * (i + 1) for i in range(len(cov))]
    best = max(range(len(cov)), key=lambda i: (cov[i], i))  # ties: the newer
    assert sorted(int(s) for s in os.listdir(d / "checkpoints")) == sorted({steps[-2], steps[-1], steps[best]})
    assert [r["best_coverage"] for r in res.rows] == list(np.maximum.accumulate(cov))
    for which, i in (("best", best), ("latest", -1), (steps[-2], -2)):
        notes = []
        ev = evaluate_run(str(d), log=notes.append, checkpoint=which)
        assert ev["step"] == steps[i] and ev["coverage"] == pytest.approx(cov[i], abs=1e-6), which
        assert notes == [f"using checkpoint step {steps[i]} (iteration {steps[i] // 2}), {ev['checkpoint']}"]
        assert which != "best" or ev["checkpoint"].startswith("the best by evaluation coverage")
    rc, _, err = _call(["eval", str(d), "--checkpoint", "3"], capsys)
    assert rc == 1 and err.count("\n") == 1 and "no such step" in err and str(steps[-1]) in err
    # a damaged best step falls back to the newest intact one, with one warning
    if best < len(cov) - 2:
        _damage(d / "checkpoints" / str(steps[best]), "truncate")
        notes = []
        ev = evaluate_run(str(d), log=notes.append)
        assert ev["step"] == steps[-1] and len(notes) == 2 and f"step {steps[best]} is damaged" in notes[0]


def test_every_checkpoint_damaged_is_one_line(trained, tmp_path, capsys):
    src, _ = trained
    d = tmp_path / "run"
    shutil.copytree(src, d)
    for s in ("2", "4"):
        _damage(d / "checkpoints" / s, "flip")
    rc, _, err = _call(["eval", str(d)], capsys)
    assert rc == 1 and err.count("\n") == 1 and "no intact checkpoint" in err and "step 4" in err and "step 2" in err


def test_metrics_log_damaged_or_emptied_is_rebuilt_on_resume(trained, tmp_path):
    from gcil_jax.driver import run
    from gcil_jax.rundir import read_rows

    src, full = trained
    # (a torn last line alone is read past everywhere: test_a_torn_last_line_is_skipped_when_reading)
    for name, text in (("emptied", ""), ("garbage", '{"iteration": 1, "env_st\n' + "\x00\xff junk\n" * 3)):
        d = tmp_path / name
        shutil.copytree(src, d)
        shutil.rmtree(d / "checkpoints" / "4")  # resume from iteration 1
        (d / "metrics.jsonl").write_text(text)
        log = []
        res = run(CFG, str(d), resume=True, progress=False, plot=False, log=log.append)
        assert [m for m in log if "the log is rebuilt from the checkpoint" in m], (name, log)
        assert [r["coverage"] for r in read_rows(str(d / "metrics.jsonl"))] == [r["coverage"] for r in full.rows]
        assert len(res.rows) == 2


def test_a_torn_last_line_is_skipped_when_reading(tmp_path):
    from gcil_jax.rundir import read_rows

    p = tmp_path / "metrics.jsonl"
    p.write_text('{"iteration": 1, "env_steps": 1, "coverage": 0.1}\n{"iteration": 2, "env_st')
    assert [r["iteration"] for r in read_rows(str(p))] == [1]
    p.write_text('{"iteration": 1, "env_st\n{"iteration": 2, "env_steps": 1, "coverage": 0.1}\n')
    with pytest.raises(ValueError, match="line 1: not a metrics row"):
        read_rows(str(p))


def test_overwrite_removes_everything_the_old_run_wrote(trained, tmp_path):
    from gcil_jax.driver import run

    src, _ = trained
    d = tmp_path / "run"
    shutil.copytree(src, d)
    for name in ("tb/events.out", "coverage_map.png", "disc_map.png"):
        (d / name).parent.mkdir(exist_ok=True)
        (d / name).write_text("old")
    (d / "notes.txt").write_text("the user's")
    run(CFG, str(d), max_iters=1, overwrite=True, progress=False, plot=False, log=lambda s: None)
    assert sorted(os.listdir(d)) == ["checkpoints", "config.json", "metrics.csv", "metrics.jsonl", "notes.txt", "run.json"]
    assert sorted(os.listdir(d / "checkpoints")) == ["2"]
    # without --overwrite (a folder holding no run) nothing but stale metrics is removed
    fresh = tmp_path / "fresh"
    (fresh / "tb").mkdir(parents=True)
    (fresh / "tb" / "other_runs_events").write_text("theirs")
    (fresh / "metrics.jsonl").write_text("stale\n")
    run(CFG, str(fresh), max_iters=1, progress=False, plot=False, log=lambda s: None)
    assert (fresh / "tb" / "other_runs_events").read_text() == "theirs"
    assert len((fresh / "metrics.jsonl").read_text().splitlines()) == 1


def test_a_full_disk_is_one_line(tmp_path):
    """A checkpoint write that fails (here: a file-size limit, as a full disk fails it) ends the
    run with one line, exit 1."""
    code = ("import resource, sys\nresource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
            "from gcil_jax.cli import entry\nsys.argv = ['gcil-jax'] + sys.argv[1:]\nentry()\n")
    d = tmp_path / "run"
    args = ["train", "--algo", "her", "--hidden", "32,32", "--disc-hidden", "32,32", "--n-envs", "2",
            "--updates-per-cycle", "4", "--cycles-per-chunk", "2", "--chunks-per-iter", "2", "--batch-size", "32",
            "--expert-batch-size", "16", "--buffer-episodes", "40", "--n-demos", "4", "--seeds", "2",
            "--total-steps", "2400", "--lr-decay", "none", "--out", str(d)]
    # as from a user's shell: without the TF_CPP_MIN_LOG_LEVEL that importing jax in this test
    # process set; the suite's compilation cache is read but not written (that would hit the limit too)
    env = {k: v for k, v in os.environ.items() if k != "TF_CPP_MIN_LOG_LEVEL"}
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "1000000"
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 1, r.stderr[-3000:]
    # one line in all: XLA's own C++ log (on some CPUs an ERROR-level machine-feature notice for each
    # executable read from the cache) is hidden by the command too
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "cannot write checkpoint step 2" in lines[0], r.stderr[-3000:]


# ------------------------------------------------------------------ demo files outside the task
def test_demo_values_outside_the_task_are_refused(tmp_path, env, demos):
    from gcil_jax import demos as dm

    good = tmp_path / "good.npz"
    dm.save(str(good), env, demos)
    z = dict(np.load(good))
    for key, idx, value, msg in (("states", (1, 3, 0), 100.0, "'states' has 100 at episode 1, step 3, dimension 0, "
                                                                "outside four_rooms's bounds [-19.5, 3.5]"),
                                 ("actions", (2, 0, 1), 1e30, "'actions' has 1e+30 at episode 2, step 0, dimension 1, "
                                                              "outside four_rooms's bounds [-1, 1]"),
                                 ("goals", (0, 1), -30.0, "'goals' has -30 at episode 0, dimension 1"),
                                 ("states", (0, 0, 1), np.nan, "NaN or inf (episode 0, step 0, dimension 1)")):
        bad = {k: v.copy() for k, v in z.items()}
        bad[key][idx] = value
        p = tmp_path / f"{key}.npz"
        np.savez(p, **bad)
        with pytest.raises(dm.DemoFileError) as e:
            dm.load(str(p), env)
        assert msg in str(e.value)
    # padding past each demo's length is not checked
    bad = {k: v.copy() for k, v in z.items()}
    i = int(np.argmin(bad["lengths"]))
    bad["states"][i, bad["lengths"][i] + 1:] = 1e6
    np.savez(tmp_path / "pad.npz", **bad)
    dm.load(str(tmp_path / "pad.npz"), env)


def test_misleading_demo_messages(tmp_path, env):
    from gcil_jax import demos as dm

    np.save(tmp_path / "a.npy", np.zeros(3))
    (tmp_path / "r.npz").write_bytes(random.Random(0).randbytes(3000))
    for path, msg in ((tmp_path, "is a folder; give the .npz file"),
                      (tmp_path / "a.npy", "holds one bare array (.npy)"),
                      (tmp_path / "r.npz", "is not an .npz archive")):
        with pytest.raises(dm.DemoFileError, match=re.escape(msg)):
            dm.load(str(path), env)


# ------------------------------------------------------------------ fuzz
def _fuzz_demo_file(r: random.Random, good: dict, path) -> None:
    """A demo file broken in one to three random ways (each alone makes it invalid)."""
    d = {k: v.copy() for k, v in good.items()}
    for _ in range(r.randint(1, 3)):
        how = r.choice(["drop", "shape", "dtype", "value", "env", "version", "lengths", "extra_dims", "bytes",
                        "truncate", "npy", "empty", "object"])
        key = r.choice(["states", "actions", "goals", "lengths", "env", "version"])
        if how == "bytes":
            path.write_bytes(r.randbytes(r.randint(0, 4000)))
            return
        if how == "npy":
            np.save(open(path, "wb"), d["states"])
            return
        if how == "drop" and key in ("states", "goals", "lengths", "env"):
            d.pop(key, None)
        elif how == "shape" and key in d and key in ("states", "actions", "goals", "lengths"):
            d[key] = d[key].reshape(-1)[: max(1, d[key].size - r.randint(1, 5))]
        elif how == "dtype" and key in ("states", "actions", "goals") and key in d:
            d[key] = d[key].astype(r.choice([np.int32, np.bool_, np.complex64]))
        elif (how == "value" and key in ("states", "actions", "goals") and key in d
              and np.issubdtype(d[key].dtype, np.floating)):
            a = d[key]
            a.reshape(-1)[0] = r.choice([np.nan, np.inf, -np.inf, 1e30, -1e30, 1e6])  # step 0: within every length
        elif how == "env":
            d["env"] = np.asarray(r.choice(["block_pusher", "mars", "", "four_rooms "]))
        elif how == "version":
            d["version"] = r.choice([np.asarray(7), np.asarray([1, 2]), np.asarray(1.5), np.asarray("2")])
        elif how == "lengths" and "lengths" in d and d["lengths"].size:
            d["lengths"] = d["lengths"].copy()
            d["lengths"][0] = r.choice([0, -3, 10_000])
        elif how == "extra_dims" and "states" in d:
            d["states"] = d["states"][..., None]
        elif how == "empty":
            d = {k: v[:0] if k in ("states", "actions", "goals", "lengths") else v for k, v in d.items()}
        elif how == "object":
            d[key] = np.array([{"a": 1}], dtype=object)
        else:  # the draw did not apply: break the file for sure
            d["goals"] = np.zeros((1, 7), np.float32)
    if r.random() < 0.1:
        with open(path, "wb") as f:
            np.savez(f, **d)
        size = path.stat().st_size
        with open(path, "r+b") as f:
            f.truncate(r.randint(0, size - 1))
        return
    with open(path, "wb") as f:
        np.savez(f, **d)


def _good_flag(r: random.Random, name: str) -> list[str]:
    f = FIELDS[name]
    m, kind = f.metadata, field_kind(f)
    flag = "--" + flag_name(name)
    if kind == "bool":
        return [flag if r.random() < 0.5 else "--no-" + flag_name(name)]
    if m["choices"]:
        return [flag, r.choice(list(m["choices"]))]
    if kind == "int":
        lo = m["lo"] or 0
        return [flag, str(r.randint(lo + (1 if m["lo_open"] else 0), lo + 3))]
    if kind == "float":
        lo, hi = m["lo"] or 0.0, m["hi"] if m["hi"] is not None else 2.0
        return [flag, repr(r.uniform(lo, hi) if not (m["lo_open"] or m["hi_open"]) else (lo + hi) / 2)]
    if kind == "sizes":
        return [flag, ",".join(str(r.randint(1, 8)) for _ in range(r.randint(1, 3)))]
    return []


SAFE_TRAIN = [n for n in FIELDS if n not in ("env", "demos", "recipe", "recipe_version", "devices", "total_steps", "seeds",
                                             "buffer_episodes") and not FIELDS[n].metadata["only"]]  # no task options


def _bad_value(r: random.Random) -> tuple[str, list[str]]:
    """A field and a token it must refuse."""
    name = r.choice([n for n in FIELDS if n not in ("recipe", "recipe_version", "demos")])
    f = FIELDS[name]
    m, kind = f.metadata, field_kind(f)
    flag = "--" + flag_name(name)
    if kind == "bool":
        return name, [flag + "=" + r.choice(["x", "2", ""])]
    if m["choices"]:
        return name, [flag, r.choice(["", "nope", "Four_Rooms", "-1"])]
    if kind == "sizes":
        return name, [flag, r.choice(["", "a,b", "0", "-4,4", "3.5", "64,,64"])]
    opts = ["abc", "", "1e", "0x10"] + (["nan", "inf", "-inf"] if kind == "float" else ["1.5"])
    if m["lo"] is not None:
        opts.append(str(m["lo"] - 1 if kind == "int" else m["lo"] - 0.5))
    if m["hi"] is not None:
        opts.append(str(m["hi"] + 1))
    return name, [flag, r.choice(opts)]


CASES = 800


def test_fuzz_cli_and_demo_files(tmp_path, capsys, env, demos):
    """Seeded random bad inputs: argument lists (every subcommand) and broken demo files.  Each
    case must exit 1 or 2 with one line on stderr and no traceback, and the existing run folder
    must be left exactly as it was."""
    from gcil_jax import demos as dm

    r = random.Random(20261217)
    run = _fake_run(tmp_path)
    before = _snapshot(run)
    good_path = tmp_path / "good.npz"
    dm.save(str(good_path), env, demos)
    good = dict(np.load(good_path))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    toml = tmp_path / "bad.toml"
    new = str(tmp_path / "new_run")

    def bad_train(r):
        kind = r.choice(["value", "unknown", "foreign", "out", "config", "resume", "existing", "demos_for_her",
                         "devices", "demo_file"])
        if kind == "value":
            return _bad_value(r)[1]
        if kind == "unknown":
            return [r.choice(["--dleta", "--seed-s", "--x", "-z", "--total_steps", "--hidden-sizes"]), "1"]
        if kind == "foreign":
            return r.choice([["--env", "block_pusher", "--walls", "slide"], ["--pusher-dynamics", "authors"],
                             ["--env", "four_rooms", "--physics", "mujoco"]])
        if kind == "out":
            return ["--out", r.choice(["", str(a_file), str(a_file / "sub")])]
        if kind == "config":
            toml.write_bytes(r.choice([b"\x00\xff", b"[learner]\nwidth = 3\n", b"delta = 'x'\n", b"[nope]\na = 1\n",
                                       b"hidden = [1, 'a']\n", b"env = 5\n", b"seeds = 0\n", b"delta = nan\n",
                                       b"algo = ['her']\n", b"walls = 'refuse'\nenv = 'block_pusher'\n"]))
            return ["--config", str(toml)]
        if kind == "resume":
            return ["--resume", str(run)] + r.choice([["--algo", "bc"], ["--seeds", "4"], ["--hidden", "7"],
                                                      ["--recipe", "paper"], ["--overwrite"], ["--delta", "0.9"],
                                                      ["--out", new]])
        if kind == "existing":
            return ["--out", str(run)]
        if kind == "demos_for_her":
            return ["--algo", "her", "--demos", str(good_path)]
        if kind == "devices":
            return ["--devices", "64"]
        p = tmp_path / f"fuzz_{r.randrange(10**9)}.npz"
        _fuzz_demo_file(r, good, p)
        return ["--algo", r.choice(["bc", "goalgail", "gail", "bc_her"]), "--demos", str(p), "--out", new]

    other = {
        "eval": lambda r: [r.choice([str(tmp_path / "none"), str(a_file), str(tmp_path), str(run)])]
        + r.choice([[], ["--eval-noise", "5"], ["--eval-noise", "x"]]),
        "demos": lambda r: r.choice([["--n", "0"], ["--eps", "2"], ["--sigma", "-1"], ["--env", "mars"],
                                     ["--env", "block_pusher", "--walls", "refuse"], ["--pusher-dynamics", "light"],
                                     ["--out", str(tmp_path)], ["--out", str(a_file / "x.npz")], ["--seed", "x"]]),
        "plot": lambda r: r.choice([["curve", str(tmp_path / "none")], ["map", str(run)], ["disc", str(a_file)],
                                    ["curve", str(run), "--out", str(tmp_path)], ["coverage", str(run), "--goal", "1"],
                                    ["curve", str(run), "--seed-index", "x"]]),
        "bench": lambda r: r.choice([["--env", "mars"], ["--algo", "nope"], ["--seeds", "0"], ["--seeds", "x"],
                                     ["--scale-envs", "a"], ["--out", str(tmp_path / "t.md")], ["--cycles", "0"],
                                     ["--repeats", "0"], ["--env-steps", "--physics", "gpu"], ["--env-steps", "--n-envs", "0"],
                                     ["--env", "four_rooms,block_pusher"]]),
        "experiment": lambda r: r.choice([["fig9"], ["fig3", "--seeds", "0"], ["fig3", "--env", "mars"],
                                          ["fig3", "--eval-noise", "3"], ["report", "--root", str(tmp_path / "none")],
                                          ["fig3", "--recipe", "nope"], ["fig3", "--total-steps", "0"]]),
        "compare": lambda r: r.choice([[], ["--out", new, ":delta=0.1"], ["--out", new, "a:delta"],
                                       ["--out", new, "--env", "block_pusher", "a:walls=refuse"], ["--out", new, "a:delta=5"], ["--out", new, "a:nope=1"],
                                       ["--out", new, "--from-run", "x"], ["--out", new, "--env", "mars", "a:delta=0.1"],
                                       ["--out", new, "--seeds", "0"]]),
    }
    cases = 0
    for i in range(CASES):
        cmd = r.choice(["train"] * 6 + list(other))
        if cmd == "train":
            bad = bad_train(r)
            argv = ["train"]
            # good flags first (never one that a bad config file sets), the bad part last: nothing overrides it
            for name in r.sample([n for n in SAFE_TRAIN if n not in ("delta", "hidden", "algo")], r.randint(0, 4)):
                argv += _good_flag(r, name)
            argv += bad
        else:
            argv = [cmd] + other[cmd](r)
        rc, out, err = _call(argv, capsys)
        lines = [x for x in err.splitlines() if x.strip()]
        assert rc in (1, 2), (argv, rc, out[-500:], err[-2000:])
        assert len(lines) == 1 and lines[0].startswith("gcil-jax"), (argv, err[-2000:])
        assert "Traceback" not in err and "unexpected error" not in err, (argv, err)
        assert _snapshot(run) == before, argv
        assert not os.path.exists(new) or not os.listdir(new), argv
        cases += 1
    assert cases == CASES
