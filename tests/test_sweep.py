"""Sweeps: a grid of per-row values is one program whose rows equal single runs; the sweep
driver writes one resumable run directory per point and a summary with IQM intervals."""
import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import close_at_scale, tiny
from gcil_jax import hyper as hp
from gcil_jax import sweep
from gcil_jax import train as tr

TIMING = {"wall_time", "env_steps_per_s", "updates_per_s", "eval_s"}
# goalgail with per-seed built-in demos: every per-row value is read somewhere (the expert's noise
# differs, so each row draws its own demos)
# (delta annealed every 2 rollouts: a row's annealing factor reaches its reward within the chunk)
BASE = tiny(algo="goalgail", disc_updates_per_cycle=2, devices=1, delta_anneal_every=2)
POINTS = [dict(delta=0.1, delta_anneal=0.5, actor_lr=3e-4, critic_lr=2e-3, gp_weight=1.0, relabel_p=0.5, noise_eps=0.3, polyak=0.9,
               demo_eps=0.2, gamma=0.97),
          dict(delta=0.5, actor_lr=1e-3, critic_lr=1e-3, gp_weight=10.0, relabel_p=0.8, noise_eps=0.1, polyak=0.95,
               demo_eps=0.0, gamma=0.99)]



def _build(cfgs, env):
    from gcil_jax.runs import build

    prog = hp.program_config(cfgs, sum(c.seeds for c in cfgs))
    rows = [hp.resolve(c, env) for c in cfgs for _ in range(c.seeds)]
    return build(prog, env, rows=rows)[2]


def test_row_i_of_a_sweep_equals_the_single_run_of_its_point(env):
    cfgs = [dataclasses.replace(BASE, **p) for p in POINTS]
    assert len({hp.static_key(c) for c in cfgs}) == 1  # one program
    swept = _build(cfgs, env)
    before = tr.TRACE_COUNT["chunk"]
    Lw = swept.init(jnp.array([0, 0]))  # both points train seed 0
    for _ in range(2):
        Lw, info_w = swept.chunk(Lw)
    assert tr.TRACE_COUNT["chunk"] - before == 1  # the whole grid: one trace, one compile
    # row 0 against its single run (the sweep-driver test below checks row 1 against its plain run)
    single = _build(cfgs[:1], env)
    Ls = single.init(jnp.array([0]))
    for _ in range(2):
        Ls, info_s = single.chunk(Ls)
    for a, b in zip(jax.tree.leaves(Lw), jax.tree.leaves(Ls)):
        close_at_scale(np.asarray(a[0]), np.asarray(b[0]))
    for k in info_s:
        np.testing.assert_allclose(np.asarray(info_w[k])[0], np.asarray(info_s[k])[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(swept.evaluate(Lw))[0], np.asarray(single.evaluate(Ls))[0])
    # the rows really differ (the values reach the program): demos, actor, critic
    assert not np.allclose(np.asarray(Lw.expert.obs[0]), np.asarray(Lw.expert.obs[1]))
    assert not np.allclose(np.asarray(jax.tree.leaves(Lw.actor)[0][0]), np.asarray(jax.tree.leaves(Lw.actor)[0][1]))


def test_values_that_change_shapes_make_programs_of_their_own():
    # a penalty computed or not is a branch of the program: weight 0 runs apart from positive weights
    gp = sweep.make_points({"gp_weight": (0.0, 1.0, 10.0)}, lambda v: dataclasses.replace(BASE, **v))
    assert [[p.name for p in g] for g in sweep.programs(gp)] == [["gp_weight=0"], ["gp_weight=1", "gp_weight=10"]]
    pts = sweep.make_points({"delta": (0.1, 0.3), "hidden": ((16,), (32, 32))},
                            lambda v: dataclasses.replace(BASE, **v))
    assert [p.name for p in pts] == ["delta=0.1_hidden=16", "delta=0.1_hidden=32x32", "delta=0.3_hidden=16",
                                     "delta=0.3_hidden=32x32"]
    groups = sweep.programs(pts)
    assert [[p.name for p in g] for g in groups] == [["delta=0.1_hidden=16", "delta=0.3_hidden=16"],
                                                   ["delta=0.1_hidden=32x32", "delta=0.3_hidden=32x32"]]


@pytest.mark.parametrize("text, match", [
    ("delta", "FIELD=V1,V2"), ("dleta=0.1,0.2", "did you mean delta"), ("seeds=1,2", "cannot be a sweep axis"),
    ("delta=0.1,", "empty value"), ("delta=2", "delta must be in"), ("delta=0.1 delta=0.2", "twice"),
    ("delta=0.1,0.1", "repeats"), ("hidden=64,x", "sizes like"), ("", "at least one")])
def test_bad_grids_are_refused_naming_the_problem(text, match):
    with pytest.raises(ValueError, match=match):
        sweep.parse_grid(text)


def test_grid_values_parse_as_flags_do():
    g = sweep.parse_grid("delta=0.1,0.3 actor-lr=1e-4,1e-3 hidden=64x64,128 expert-replay=true,false")
    assert g == {"delta": (0.1, 0.3), "actor_lr": (1e-4, 1e-3), "hidden": ((64, 64), (128,)),
                 "expert_replay": (True, False)}


def test_sweep_writes_a_run_per_point_that_resumes_and_matches_a_plain_run(tmp_path, monkeypatch):
    from gcil_jax.driver import run

    monkeypatch.chdir(tmp_path)
    grid = {"delta": (0.1, 0.5)}
    # one device for both (rows split 2 + 2 against seeds split 1 + 1 round differently, measured: 0.4% by
    # iteration 2; on one device the rows agree to 1e-6)
    base = dataclasses.replace(BASE, seeds=2, devices=1, total_steps=3 * 2 * 2 * 2 * 300)  # three iterations
    pts = sweep.make_points(grid, lambda v: dataclasses.replace(base, **v))
    out = str(tmp_path / "sw")
    logs = []
    s = sweep.run_sweep(out, grid, pts, progress=False, log=logs.append, max_iters=1)  # stops after 1 iteration
    assert [e["status"] for e in s["points"]] == ["stopped", "stopped"]
    with pytest.raises(Exception, match="already holds a sweep"):
        sweep.run_sweep(out, grid, pts, progress=False, log=logs.append)
    g2, pts2 = sweep.read_spec(out)
    assert g2 == grid and [p.cfg for p in pts2] == [p.cfg for p in pts]
    s = sweep.run_sweep(out, g2, pts2, resume=True, progress=False, log=logs.append)
    assert [e["status"] for e in s["points"]] == ["done", "done"]
    assert any("compiled chunk" in line and "2 configs x 2 seeds" in line for line in logs)
    # a finished sweep resumes to nothing (no program is built)
    n = len(logs)
    sweep.run_sweep(out, g2, pts2, resume=True, progress=False, log=logs.append)
    assert any("finished already" in line for line in logs[n:]) and not any("compiled" in line for line in logs[n:])
    # each point is a plain run of its config: the same rows as training it alone (uninterrupted)
    alone = run(pts[1].cfg, str(tmp_path / "alone"), progress=False, log=lambda m: None, plot=False)
    with open(os.path.join(out, pts[1].name, "metrics.jsonl")) as f:
        rows = [json.loads(line) for line in f]
    assert len(rows) == len(alone.rows) == 3
    for a, b in zip(rows, alone.rows):
        for k in set(b) - TIMING:
            np.testing.assert_allclose(a[k], b[k], rtol=1e-4, atol=1e-5, err_msg=k)
    # the summary: one line per point with the IQM interval, and the plot
    md = open(os.path.join(out, "summary.md")).read()
    assert "IQM [95% CI]" in md and md.count("| done |") == 2
    assert os.path.getsize(os.path.join(out, "sweep.png")) > 10_000
    with open(os.path.join(out, "summary.json")) as f:
        e = json.load(f)["points"][1]
    assert e["iqm_lo"] <= e["iqm"] <= e["iqm_hi"] and e["seeds"] == 2


def test_iqm_interval_against_a_direct_computation():
    from scipy import stats as sst

    from gcil_jax.stats import aggregate

    x = np.array([0.1, 0.5, 0.55, 0.6, 0.95, 0.7, 0.62, 0.58])
    a = aggregate(x, reps=500)
    assert a["iqm"] == pytest.approx(sst.trim_mean(x, 0.25))
    assert a["mean"] == pytest.approx(x.mean()) and a["std"] == pytest.approx(x.std())
    assert a["iqm_lo"] < a["iqm"] < a["iqm_hi"] and a["iqm_hi"] - a["iqm_lo"] < 0.5
    assert aggregate(x, reps=500) == a  # seeded


@pytest.mark.parametrize("argv, match", [
    (["sweep", "--seeds", "2"], "give --grid"),
    (["sweep", "--grid", "delta=0.1,0.3", "--delta", "0.2"], "is a flag and a --grid axis"),
    (["sweep", "--grid", "dleta=0.1"], "did you mean delta"),
    (["sweep", "--grid", "walls=slide,refuse", "--env", "block_pusher"], "option of four_rooms"),
    (["sweep", "--resume", "NOPE"], "holds no sweep"),
    (["sweep", "--resume", ".", "--grid", "delta=0.1"], "drop --grid"),
    (["sweep", "--resume", ".", "--delta", "0.1"], "drop --delta")])
def test_sweep_command_errors_are_one_line(argv, match, capsys, tmp_path, monkeypatch):
    from gcil_jax import cli

    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("gcil-jax sweep: error:") and match in err and "\n" not in err
