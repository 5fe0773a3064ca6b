"""Benchmark counters, learning-rate schedules, early stopping and the figure runner's logic."""
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import tiny
from gcil_jax.experiments import figures
from gcil_jax import bench
from gcil_jax import learner as train_lib
from gcil_jax.cli import main as cli_main
from gcil_jax.driver import run


def test_flop_count_matches_the_matmul_formula():
    b, n, m = 32, 48, 24
    x, w = jnp.ones((b, n)), jnp.ones((n, m))
    assert bench._flops(lambda x, w: x @ w, x, w) == pytest.approx(2 * b * n * m, rel=0.01)


def test_matmul_peak_is_a_positive_rate():
    r = bench.matmul_peak(8, 16, steps=4, repeats=1)
    assert np.isfinite(r) and r > 0


def test_total_updates_rounds_up_to_whole_iterations(env):
    cfg = tiny(algo="her")  # 2 envs x 300 steps x 2 cycles x 2 chunks = 2400 steps per iteration
    assert train_lib.steps_per_iter(cfg, env) == 2400
    assert train_lib.total_updates(tiny(total_steps=2401), env) == 2 * (2 * 2 * 4)
    assert train_lib.total_updates(tiny(algo="bc", total_steps=17), env) == math.ceil(17 / 16) * 16


def test_lr_decay_reaches_the_final_fraction_at_the_last_update(env):
    cfg = tiny(lr_decay="linear", lr_final=0.1)
    n = train_lib.total_updates(cfg, env)
    sched = train_lib.lr_schedule(cfg, env, 1e-3)
    assert float(sched(0)) == pytest.approx(1e-3)
    assert float(sched(n // 2)) == pytest.approx(5.5e-4, rel=1e-3)  # the midpoint halfway
    assert float(sched(n)) == pytest.approx(1e-4, rel=1e-4)
    assert train_lib.lr_schedule(tiny(), env, 1e-3) == 1e-3


def test_stop_when_stops_after_the_first_iteration_and_can_resume(tmp_path):
    cfg = tiny(algo="bc", total_steps=64)  # 4 iterations of 16 updates
    seen = []
    res = run(cfg, str(tmp_path), progress=False, plot=False, log=lambda s: None,
              stop_when=lambda row: seen.append(row["iteration"]) or True)
    assert res.status == "stopped" and seen == [1] and len(res.rows) == 1
    rows = figures.run_variant(cfg, str(tmp_path), log=lambda s: None)  # resumes to the end
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4]
    msgs = []
    again = figures.run_variant(cfg, str(tmp_path), log=msgs.append)  # complete: not retrained
    assert again == rows and any("reused" in m for m in msgs)


def _rows(final, n=4):
    return [{"iteration": i + 1, "env_steps": 1000 * (i + 1), "updates": 10 * (i + 1), "wall_time": 1.0 + i,
             "coverage": final * (i + 1) / n, "coverage_seed0": final * (i + 1) / n} for i in range(n)]


def test_claim_lines_follow_the_numbers():
    good = {"goalgail": _rows(0.8), "her": _rows(0.3), "gail": _rows(0.5)}
    assert "holds" in figures.claim("fig3", good) and "does not hold" not in figures.claim("fig3", good)
    bad = dict(good, her=_rows(0.9))
    assert "does not hold" in figures.claim("fig3", bad)
    tie = {"goalgail": _rows(0.05), "her": _rows(0.049), "gail": _rows(0.049)}  # within the margin: no win
    assert "does not hold" in figures.claim("fig3", tie)
    fig4 = {f"{a}_{k}": _rows(v) for a in ("bc", "bc_her", "goalgail") for k, v in (("relabel", 0.6), ("norelabel", 0.4))}
    assert "does not hold" not in figures.claim("fig4", fig4)
    fig4["goalgail_norelabel"] = _rows(0.7)
    line = figures.claim("fig4", fig4)
    assert "goalgail: does not hold" in line and "bc: holds" in line and "bc_her: holds" in line


def test_variants_cover_each_figure_and_use_the_papers_noisy_expert():
    from gcil_jax.demos import SUBOPTIMAL

    for name in figures.FIGURES:
        assert figures.variants(name, "four_rooms")
    noisy = dict(figures.variants("fig5", "block_pusher"))["goalgail_noisy"]
    assert (noisy["demo_eps"], noisy["demo_sigma"]) == SUBOPTIMAL["block_pusher"]
    labels = [lab for lab, _ in figures.variants("disc_inputs", "four_rooms")]
    assert len(labels) == 9 and "sag_6demos" in labels
    with pytest.raises(ValueError):
        figures.variants("fig9", "four_rooms")


def test_report_gathers_summaries(tmp_path):
    for folder, claim in (("fig3_quick", "holds (x)"), ("fig3_paper", "holds (y)")):
        d = tmp_path / "figures" / "four_rooms" / folder
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps({
            "figure": "fig3", "env": "four_rooms", "command": "python -m experiments.figures fig3 --quick",
            "machine": "m", "wall_s": 12.0, "claim": f"goalGAIL beats HER and GAIL: {claim}", "pngs": ["curves.png"],
            "final": {}, "table": "| variant |"}))
    out = figures.report(str(tmp_path / "figures"), str(tmp_path / "docs" / "RESULTS.md"))
    text = open(out).read()
    assert "fig3 — four_rooms" in text and "../figures/four_rooms/fig3_quick/curves.png" in text
    # the summary table names each run's version, the recipe included
    assert "| four_rooms | fig3 | quick | goalGAIL beats HER and GAIL: holds (x) |" in text
    assert "| four_rooms | fig3 | full, `paper` recipe | goalGAIL beats HER and GAIL: holds (y) |" in text


def test_redraw_recomputes_the_claim_from_curves_csv_and_names_the_axis(tmp_path, capsys):
    from gcil_jax.experiments.compare import write

    def rows(level, per_step):  # two seeds, four evaluations of 60k env steps
        return [dict(iteration=i, env_steps=60_000 * i, updates=int(60_000 * i * per_step), wall_time=5.0 * i,
                     coverage=level * i / 4, coverage_seed0=level * i / 4 - 0.01, coverage_seed1=level * i / 4 + 0.01)
                for i in range(1, 5)]

    for folder, per_step in (("fig3_quick", 100 / 2400), ("fig3_paper", 200 / 300)):
        res = {"goalgail": rows(0.8, per_step), "her": rows(0.3, per_step), "gail": rows(0.5, per_step)}
        d = tmp_path / "four_rooms" / folder
        d.mkdir(parents=True)
        write(res, str(d), "t", env="four_rooms")
        (d / "summary.json").write_text(json.dumps({
            "figure": "fig3", "env": "four_rooms", "command": "c", "machine": "m", "wall_s": 1.0,
            "claim": "old", "pngs": ["curves.png"], "final": {}, "table": ""}))
    assert len(figures.redraw(str(tmp_path))) == 2  # (the CLI then reports into docs/figures.md)
    quick = json.loads((tmp_path / "four_rooms" / "fig3_quick" / "summary.json").read_text())["claim"]
    expect = figures.claim("fig3", {"goalgail": rows(0.8, 0), "her": rows(0.3, 0), "gail": rows(0.5, 0)})
    assert quick.startswith(expect) and "240,000 env steps, `fast` recipe: 0.042 updates" in quick
    assert "not a reading of sample efficiency" in quick
    paper = json.loads((tmp_path / "four_rooms" / "fig3_paper" / "summary.json").read_text())["claim"]
    assert "`paper` recipe: 0.67 updates per env step (the authors': 0.67; a reading" in paper
    assert "Judged at" in (tmp_path / "four_rooms" / "fig3_quick" / "summary.md").read_text()
    assert cli_main(["experiment", "redraw", "--root", str(tmp_path / "empty")]) == 1
    assert "no figure with a curves.csv" in capsys.readouterr().err


def test_figure_cli_rejects_bad_input(capsys):
    assert cli_main(["experiment", "fig3", "--env", "mars"]) == 1
    assert "unknown env" in capsys.readouterr().err
    assert cli_main(["experiment", "fig2", "--env", "block_pusher"]) == 1
    assert "Four Rooms" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main(["experiment", "fig3", "--eval-noise", "-0.1"])
    assert "eval-noise must be in [0, 1]" in capsys.readouterr().err
    # the flag reaches the runs' config (the authors evaluated with noise 0.15)
    assert figures.base_config("four_rooms", True, None, None, "fast", 0.15).eval_noise == 0.15
    # by default the recipe's: the authors' noisy evaluation in Four Rooms' paper recipe only
    assert figures.base_config("four_rooms", True, None, None, "paper").eval_noise == 0.15
    assert figures.base_config("four_rooms", True, None, None, "fast").eval_noise == 0.0


def test_defaults_are_the_tuned_recipe_and_figures_keep_fast():
    import dataclasses

    from gcil_jax.cli import _train_config, parser as build_parser
    from gcil_jax.config import Config

    cfg = _train_config(build_parser().parse_args(["train"]))
    # the base defaults with the authors' 5e6-transition buffer (300-step episodes) and goalGAIL's greedy env
    assert cfg == dataclasses.replace(Config(), buffer_episodes=16667, greedy_envs=1) and cfg.recipe == "tuned"
    assert cfg.hidden == (128, 128) and cfg.lr_decay == "linear" and cfg.total_steps == 2_400_000
    assert cfg.disc_relabel_p == 0.0
    fast = _train_config(build_parser().parse_args(["train", "--recipe", "fast"]))
    assert fast.hidden == (64, 64) and fast.lr_decay == "none" and fast.recipe == "fast"
    assert fast.disc_relabel_p is None
    # a config.json saved before lr_decay / disc_relabel_p / expert_replay / train_success existed
    # keeps the behaviour it was run with
    old = json.loads(fast.to_json())
    for k in ("lr_decay", "lr_final", "disc_relabel_p", "expert_replay", "train_success", "net_init", "disc_init",
              "goal_norm"):
        old.pop(k)
    assert Config.from_dict(dict(old, hidden=[128, 128])) == dataclasses.replace(fast, hidden=(128, 128))
    init = _train_config(build_parser().parse_args(["train", "--net-init", "glorot", "--disc-init", "orthogonal",
                                                    "--goal-norm", "desired"]))
    assert (init.net_init, init.disc_init, init.goal_norm) == ("glorot", "orthogonal", "desired")
    paper = _train_config(build_parser().parse_args(["train", "--recipe", "paper"]))
    assert (paper.net_init, paper.disc_init, paper.goal_norm, paper.reward_mix, paper.recipe) == (
        "glorot", "orthogonal", "auto", "original", "paper")
    assert (cfg.net_init, cfg.disc_init, cfg.goal_norm) == ("lecun", "lecun", "achieved")  # the default keeps flax's
    assert paper.goal_norm_desired and not dataclasses.replace(paper, algo="her").goal_norm_desired
    # the paper recipe follows the authors' per-task update counts (Fetch: 40 + 20 per cycle)
    fetch = _train_config(build_parser().parse_args(["train", "--recipe", "paper", "--env", "fetch_pick_and_place"]))
    assert (fetch.updates_per_cycle, fetch.disc_updates_per_cycle, fetch.recipe) == (40, 20, "paper")
    # ... and on Pick & Place the authors' other Fetch settings; the tuned recipe drops D's penalty
    assert (fetch.gamma, fetch.expert_relabel_p, fetch.expert_replay, fetch.full_episodes, fetch.sample_window,
            fetch.gp_weight) == (0.99, 0.8, True, True, 50, 10.0)
    tuned = _train_config(build_parser().parse_args(["train", "--env", "fetch_pick_and_place"]))
    assert (tuned.gp_weight, tuned.reward_mix, tuned.recipe) == (0.0, "original", "tuned")
    assert (paper.updates_per_cycle, paper.disc_updates_per_cycle) == (200, 100)
    assert figures.base_config("fetch_stack_two", False, None, None, "paper").updates_per_cycle == 40
    # --gamma overrides the task's discount; 1 (no discount: unbounded returns) is refused
    assert _train_config(build_parser().parse_args(["train", "--gamma", "0.99"])).gamma == 0.99
    assert cfg.gamma is None
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--gamma", "1"])
    with pytest.raises(ValueError, match="gamma must be in"):
        dataclasses.replace(cfg, gamma=1.0).validate()
    # the committed figure runs were made with `fast` (2x64, constant rates): the runner must still build them
    base = figures.base_config("four_rooms", False, None, None, None)
    assert base.recipe == "fast"
    assert dataclasses.replace(base, seeds=1, total_steps=fast.total_steps) == fast


def test_identical_run_is_found_in_sibling_figures_and_prefers_complete_ones(tmp_path, env):
    cfg = tiny(algo="her")
    n = train_lib.n_iters(cfg, env)

    def fake(fig, label, c, iters):
        d = tmp_path / fig / "runs" / label
        d.mkdir(parents=True)
        (d / "config.json").write_text(c.to_json())
        (d / "metrics.jsonl").write_text("".join(json.dumps({"iteration": i + 1, "env_steps": 100 * (i + 1), "coverage": 0.0}) + "\n" for i in range(iters)))
        return str(d)

    out = str(tmp_path / "figB")
    assert figures.identical_run(out, cfg) is None
    partial = fake("figA", "her", cfg, n - 1)
    assert figures.identical_run(out, cfg) == partial  # resumable where it is
    fake("figC_quick", "her", cfg, n)  # the quick version is never borrowed by a full figure
    fake("figD", "other", tiny(algo="her", seed=3), n)  # a different config is never borrowed
    assert figures.identical_run(out, cfg) == partial
    complete = fake("figE", "her_too", cfg, n)
    assert figures.identical_run(out, cfg) == complete


def test_a_figure_never_overwrites_a_run_with_another_config(tmp_path, capsys):
    d = tmp_path / "fig6" / "runs" / "goalgail"
    d.mkdir(parents=True)
    (d / "config.json").write_text(tiny(algo="goalgail").to_json())
    assert cli_main(["experiment", "fig6", "--out", str(tmp_path / "fig6"), "--seeds", "1", "--total-steps", "1"]) == 1
    err = capsys.readouterr().err
    assert "another configuration" in err and "Traceback" not in err
    assert json.loads((d / "config.json").read_text())["hidden"] == [32, 32]  # left as it was


def test_reference_curves_and_plotting_existing_runs(tmp_path, capsys):
    from gcil_jax.experiments import compare

    refs = compare.reference_curves("fetch_pick_and_place")
    assert set(refs) == {"gail_her", "gail", "her"}
    x, m, s = refs["gail_her"]
    assert x[1] == 25_000 and np.all(np.diff(m) >= 0)  # Pick & Place logs a best-so-far
    assert compare.reference_curves("four_rooms")["gail_her"][0][1] == 75_000
    assert compare.reference_curves("block_pusher") == {}
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps({"env": "fetch_pick_and_place"}))
    rows = [dict(iteration=i, env_steps=25_000 * i, updates=10_000 * i, wall_time=10.0 * i,
                 coverage=c, coverage_seed0=c, goal_coverage=c / 2) for i, c in enumerate([0.1, 0.3, 0.2], 1)]
    rows[2]["coverage_30"] = 0.05  # a metric logged from some row on (a resumed older run)
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "out"
    assert cli_main(["compare"] + ["--out", str(out), "--from-run", f"goalgail={run_dir}"]) == 0
    lines = (out / "curves.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[2].startswith("goalgail,2,50000,") and (out / "curves.png").exists()
    assert lines[0].endswith(",goal_coverage_mean,coverage_50_mean,coverage_30_mean")
    assert lines[2].endswith(",0.1500,,") and lines[3].endswith(",0.1000,,0.0500")
    assert cli_main(["compare"] + ["--out", str(out), "--from-run", f"x={tmp_path / 'missing'}"]) == 1
    assert "expected LABEL=DIR" in capsys.readouterr().err
    # a second seed run separately, under the same label: pooled into one two-seed curve
    run2 = tmp_path / "run2"
    run2.mkdir()
    (run2 / "config.json").write_text(json.dumps({"env": "fetch_pick_and_place"}))
    rows2 = [dict(r, coverage=0.5, coverage_seed0=0.5, goal_coverage=0.4) for r in rows[:2]]
    (run2 / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows2))
    assert cli_main(["compare"] + ["--out", str(out), "--from-run", f"goalgail={run_dir}", "--from-run", f"goalgail={run2}"]) == 0
    lines = (out / "curves.csv").read_text().splitlines()
    assert len(lines) == 3  # kept to the shorter run
    assert lines[2].startswith("goalgail,2,50000,20000,20.0,0.4000,0.1000,0.3000 0.5000,0.2750,")  # goal_coverage (0.15 + 0.4) / 2
    rows2[1]["env_steps"] = 60_000
    (run2 / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows2))
    assert cli_main(["compare"] + ["--out", str(out), "--from-run", f"goalgail={run_dir}", "--from-run", f"goalgail={run2}"]) == 1
    assert "60000 env steps where the first run of this label evaluated at 50000" in capsys.readouterr().err


def test_compare_variants_use_the_tasks_recipe_and_fail_before_training(tmp_path, capsys, monkeypatch):
    from gcil_jax.experiments import compare

    seen = {}
    monkeypatch.setattr(compare, "run_variants", lambda variants, out: seen.update(variants=variants) or {"g": []})
    monkeypatch.setattr(compare, "write", lambda results, out, title, env, reference, recipes=None:
                        seen.update(env=env, title=title, recipes=recipes))
    assert cli_main(["compare", "--out", str(tmp_path / "a"), "--env", "fetch_pick_and_place", "--recipe", "paper",
                     "--seeds", "2", "g:algo=goalgail"]) == 0
    (label, base), = seen["variants"]  # the Fetch paper recipe (40 + 20 updates per rollout), not Four Rooms'
    assert (base.env, base.updates_per_cycle, base.disc_updates_per_cycle, base.seeds) == ("fetch_pick_and_place", 40, 20, 2)
    assert (label, base.algo) == ("g", "goalgail")
    assert seen["env"] == "fetch_pick_and_place" and seen["title"].startswith("fetch_pick_and_place")
    assert seen["recipes"] == {"g": "paper"}  # the legend names each curve's recipe
    for argv, msg in ((["--env", "nowhere", "g:algo=her"], "unknown env"),
                      (["g:algo=her,gamma=2"], "variant 'g'"),
                      (["g:env=block_pusher"], "once for all variants"),
                      (["g:gamma=abc"], "not a valid"), (["g:nofield=1"], "unknown config field"),
                      (["g:expert_replay=ture"], "not a valid"), (["g:delta=-1"], "delta must be in [0, 1]"),
                      (["g:demo_eps=2"], "demo-eps must be in [0, 1]"), (["g:disc_lr=0"], "disc-lr must be > 0")):
        seen.clear()
        assert cli_main(["compare"] + ["--out", str(tmp_path / "b")] + argv) == 1
        assert not seen  # nothing trained
        captured = capsys.readouterr()
        assert msg in captured.err + captured.out
