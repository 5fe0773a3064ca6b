"""Recipes, the methods table and the configuration as one source (no training here)."""
import dataclasses
import glob
import json
import os
import re
from pathlib import Path

import pytest

from gcil_jax import recipes
from gcil_jax.cli import _train_config, main, parser
from gcil_jax.config import FIELDS, Config, RemovedOptionError, upgrade
from gcil_jax.driver import load_run_config
from gcil_jax.methods import ALGOS, METHODS
from gcil_jax.plots import plot_curve_from_run

ROOT = Path(__file__).parents[1]

# Every result row the README reports with `gcil-jax train --env E --algo A [FLAGS]`: the committed
# run directories that produced it (FLAGS: the row's command's own flags, e.g. a shorter budget).
RESULT_ROWS = [
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy1_s012"),
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy1_s34"),
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy1_s567"),
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy0_s567", ("--greedy-envs", "0")),
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy2_s012", ("--greedy-envs", "2")),
    ("four_rooms", "goalgail", "results/four_rooms_greedy_envs/logs/greedy1_s567_demos0", ("--demo-seeding", "shared")),
    # one seed per command: the default and four variants (results/four_rooms_one_seed)
    *[("four_rooms", "goalgail", f"results/four_rooms_one_seed/logs/{name}_s{s}", flags)
      for name, flags, seeds in (("base", (), range(6)), ("demos40", ("--n-demos", "40"), range(6)),
                                 ("polyak098", ("--polyak", "0.98"), range(3)),
                                 ("reps02", ("--random-eps", "0.2"), range(3)),
                                 ("fourier7", ("--fourier", "7"), (0, 1, 2, 3, 5)))
      for s in seeds],
    ("four_rooms", "goalgail", "results/sweeps/four_rooms_buffer5m/polyak=0.95", ("--greedy-envs", "0")),
    ("block_pusher", "goalgail", "results/block_pusher_authors/logs/goalgail", ("--recipe", "tuned")),
    ("block_pusher", "goalgail", "results/block_pusher_authors/logs/goalgail_s12", ("--recipe", "tuned")),
    ("block_pusher", "gail", "results/block_pusher_authors/logs/gail", ("--recipe", "tuned")),
    ("block_pusher", "gail", "results/block_pusher_authors/logs/gail_s12", ("--recipe", "tuned")),
    ("block_pusher", "her", "results/block_pusher_authors/logs/her", ("--recipe", "tuned")),
    ("block_pusher", "her", "results/block_pusher_authors/logs/her_s12", ("--recipe", "tuned")),
    ("fetch_pick_and_place", "goalgail", "results/fetch_pick_and_place_robot/logs/goalgail"),
    # one seed per command to 1.2M: tuned and the authors' recipe (results/fetch_pick_and_place_robot)
    *[("fetch_pick_and_place", algo, f"results/fetch_pick_and_place_robot/logs/{name}_1200k_s{s}", flags)
      for algo, name, flags, seeds in (("goalgail", "goalgail", (), range(3)),
                                       ("goalgail", "goalgail_paper", ("--recipe", "paper"), range(3)),
                                       ("her", "her", (), (0, 1)), ("gail", "gail", (), (0, 1)))
      for s in seeds],
    ("fetch_pick_and_place", "goalgail", "results/fetch_pick_and_place_gp0/logs/goalgail_s0"),
    ("fetch_pick_and_place", "goalgail", "results/fetch_pick_and_place_gp0/logs/goalgail_s1"),
    ("fetch_pick_and_place", "goalgail", "results/fetch_pick_and_place_gp0/logs/goalgail_s2"),
    ("fetch_pick_and_place", "her", "results/fetch_pick_and_place_gp0/logs/her"),
    ("fetch_pick_and_place", "gail", "results/fetch_pick_and_place_gp0/logs/gail"),
    ("fetch_stack_two", "goalgail", "results/fetch_stack_two_robot/logs/goalgail_window50",
     ("--seeds", "3", "--total-steps", "300000")),
    *[("fetch_stack_two", algo, f"results/fetch_stack_two_robot/logs/{name}_1200k_s{s}")
      for algo, name in (("goalgail", "goalgail_window50"), ("her", "her"), ("gail", "gail")) for s in range(3)],
    ("fetch_stack_two", "her", "results/fetch_stack_two_robot/logs/her", ("--total-steps", "300000")),
    ("fetch_stack_two", "her", "results/fetch_stack_two_robot/logs/her_s12", ("--total-steps", "300000")),
    ("fetch_stack_two", "gail", "results/fetch_stack_two_robot/logs/gail", ("--total-steps", "300000")),
    ("fetch_stack_two", "gail", "results/fetch_stack_two_robot/logs/gail_s12", ("--total-steps", "300000")),
    ("block_pusher", "goalgail", "results/block_pusher_lean/logs/goalgail", ("--recipe", "lean", "--n-step", "1")),
    ("block_pusher", "goalgail", "results/block_pusher_lean/logs/goalgail_s12", ("--recipe", "lean", "--n-step", "1")),
    ("block_pusher", "goalgail", "results/block_pusher_lean/logs/goalgail_n3_s1"),
]
RUN_ONLY = ("seed", "seeds", "devices", "recipe", "recipe_version")  # not settings of the result


def _settings(cfg: Config) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in RUN_ONLY}


@pytest.mark.parametrize("env,algo,run_dir,flags", [row if len(row) == 4 else (*row, ()) for row in RESULT_ROWS])
def test_plain_command_resolves_to_the_logged_config(env, algo, run_dir, flags):
    logged = load_run_config(str(ROOT / run_dir))
    cfg = _train_config(parser().parse_args(["train", "--env", env, "--algo", algo, *flags]))
    given = dict(zip(flags[::2], flags[1::2]))
    assert cfg.recipe == given.get("--recipe", recipes.default_name(env))
    mine, theirs = _settings(cfg), _settings(logged)
    raw = json.loads((ROOT / run_dir / "config.json").read_text())
    # Runs logged before built-in demos were drawn per seed shared one set (seed 0 draws the same
    # demos either way: demo-seed + 0); the README marks the rows of other seeds "shared demos".
    flagged = given.get("--demo-seeding")
    expected = flagged or ("per_seed" if "demo_seeding" in raw else "shared")
    assert (mine.pop("demo_seeding"), theirs.pop("demo_seeding")) == (flagged or "per_seed", expected)
    assert mine == theirs


def test_four_rooms_default_is_the_base_and_figures_use_fast():
    cfg = _train_config(parser().parse_args(["train"]))
    assert _settings(cfg) == _settings(dataclasses.replace(Config(), buffer_episodes=16667, greedy_envs=1))
    assert cfg.recipe == "tuned"
    her = _train_config(parser().parse_args(["train", "--algo", "her"]))  # the greedy env is goalGAIL's only
    assert _settings(her) == _settings(dataclasses.replace(Config(), algo="her", buffer_episodes=16667))
    fast = recipes.resolve("four_rooms", purpose="experiments")
    assert fast.recipe == "fast" and fast.hidden == (64, 64) and fast.lr_decay == "none"
    assert fast.disc_relabel_p is None  # "auto": the policy's
    paper = recipes.resolve("four_rooms", "paper")
    assert (paper.n_envs, paper.updates_per_cycle, paper.hidden, paper.net_init, paper.reward_mix) == (
        1, 200, (256, 256), "glorot", "original")
    # Fetch's paper recipe is the authors' Fetch code: gradient penalty 10, capped reward
    pnp = recipes.resolve("fetch_pick_and_place", "paper")
    assert (pnp.updates_per_cycle, pnp.disc_updates_per_cycle, pnp.gp_weight, pnp.reward_mix) == (40, 20, 10.0, "capped")


def test_layers_flags_over_config_file_over_recipe(tmp_path):
    f = tmp_path / "part.toml"
    f.write_text('[learner]\nactor_lr = 0.0005\nhidden = [48, 48]\n[method]\ndelta = 0.2\n')
    cfg = _train_config(parser().parse_args(["train", "--env", "block_pusher", "--config", str(f), "--delta", "0.4"]))
    assert cfg.actor_lr == 5e-4 and cfg.delta == 0.4 and cfg.hidden == (48, 48)
    assert cfg.disc_hidden == (128, 128) and cfg.total_steps == 700_000 and cfg.recipe == "lean"  # from the recipe
    assert cfg.n_step == 3 and cfg.n_envs == 2
    # a file may name its recipe; --recipe wins over it; --hidden sizes D alike unless --disc-hidden is given
    named = tmp_path / "named.toml"
    named.write_text('recipe = "paper"\n')
    assert _train_config(parser().parse_args(["train", "--config", str(named)])).recipe == "paper"
    assert _train_config(parser().parse_args(["train", "--config", str(named), "--recipe", "fast"])).recipe == "fast"
    flags = _train_config(parser().parse_args(["train", "--hidden", "40,40"]))
    assert flags.hidden == flags.disc_hidden == (40, 40)
    with pytest.raises(ValueError, match="unknown recipe 'nope' for four_rooms"):
        _train_config(parser().parse_args(["train", "--recipe", "nope"]))
    bad = tmp_path / "bad.toml"
    for text, msg in (("[learner]\nwidth = 3\n", "unknown config keys: width"), ('env = ["x"]\n', "unknown env"),
                      ("hidden = []\n", "at least one size"), ('algo = "xyz"\n', "unknown algo 'xyz'")):
        bad.write_text(text)
        with pytest.raises(ValueError, match=msg):
            _train_config(parser().parse_args(["train", "--config", str(bad)]))
    with pytest.raises(ValueError, match="unknown algo 'xyz'"):  # a hand-edited config.json
        Config.from_dict({"algo": "xyz"}).validate()


def test_print_config_round_trip(tmp_path, capsys):
    argv = ["train", "--env", "fetch_pick_and_place", "--algo", "gail", "--seed", "3", "--gamma", "auto"]
    assert main(argv + ["--print-config"]) == 0
    text = capsys.readouterr().out
    assert "[discriminator]" in text and 'gamma = "auto"' in text
    f = tmp_path / "cfg.toml"
    f.write_text(text)
    assert main(["train", "--config", str(f), "--print-config"]) == 0
    assert capsys.readouterr().out == text
    again = _train_config(parser().parse_args(["train", "--config", str(f)]))
    assert again == _train_config(parser().parse_args(argv))


def test_every_field_has_a_section_help_and_a_flag():
    help_text = parser()._subparsers._group_actions[0].choices["train"].format_help()
    for name, f in FIELDS.items():
        assert f.metadata["section"] and f.metadata["help"], name
        if name not in ("recipe_version",):
            assert f"--{name.replace('_', '-')}" in help_text, name
    assert "discriminator: the discriminator" in help_text  # grouped by section


def test_range_and_choice_errors_come_from_the_metadata():
    with pytest.raises(ValueError, match="delta must be in \\[0, 1\\], got 5"):
        dataclasses.replace(Config(), delta=5.0).validate()
    with pytest.raises(ValueError, match="unknown lr-decay 'cosine'"):
        dataclasses.replace(Config(), lr_decay="cosine").validate()
    with pytest.raises(SystemExit):
        parser().parse_args(["train", "--gamma", "1"])


def test_methods_table():
    assert set(ALGOS) == {"goalgail", "gail", "her", "bc", "bc_her"}
    row = lambda m: (m.uses_env, m.uses_demos, m.agent_hindsight, m.disc_reward, m.bc_loss, m.bc_annealed)  # noqa: E731
    assert row(METHODS["goalgail"]) == (True, True, True, True, False, False)
    assert row(METHODS["gail"]) == (True, True, False, True, False, False)
    assert row(METHODS["her"]) == (True, False, True, False, False, False)
    assert row(METHODS["bc"]) == (False, True, False, False, True, False)
    assert row(METHODS["bc_her"]) == (True, True, True, False, True, True)
    assert [m for m in ALGOS if METHODS[m].expert_replay_allowed] == ["goalgail", "gail", "bc_her"]


def test_no_module_compares_the_method_name():
    pattern = re.compile(r"""(?<!for )\balgo\s*(==|!=|\bin\b|\bnot in\b)\s*[("'\[]|["'](goalgail|gail|her|bc|bc_her)["']\s*(==|!=|in)\s*\w*algo""")
    offenders = []
    for path in glob.glob(str(ROOT / "gcil_jax" / "**" / "*.py"), recursive=True) + \
            glob.glob(str(ROOT / "envs" / "*.py")) + glob.glob(str(ROOT / "experiments" / "*.py")):
        if path.endswith(os.path.join("gcil_jax", "methods.py")):
            continue
        for i, line in enumerate(open(path), 1):
            if pattern.search(line):
                offenders.append(f"{path}:{i}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_old_run_directories_load(tmp_path):
    dirs = [os.path.dirname(p) for p in glob.glob(str(ROOT / "results" / "**" / "config.json"), recursive=True)]
    assert len(dirs) >= 30
    refused = 0
    for i, d in enumerate(dirs):
        cfg = load_run_config(d)  # reading and plotting an old run's logs always works
        assert cfg.validate() is cfg
        if os.path.exists(os.path.join(d, "metrics.jsonl")):
            assert os.path.getsize(plot_curve_from_run(d, str(tmp_path / f"{i}.png"))) > 0
        earlier_fetch = cfg.env.startswith("fetch_") and "arm_collisions" not in json.loads(
            open(os.path.join(d, "config.json")).read())
        try:
            load_run_config(d, rebuild=True)
            assert not earlier_fetch, d  # the earlier Fetch model's runs cannot be rebuilt
        except Exception as e:  # a removed option or model: cannot be rebuilt, and says so
            assert "no longer has" in str(e), (d, e)
            assert earlier_fetch == ("earlier Fetch model" in str(e)), (d, e)
            refused += 1
    assert 10 <= refused <= len(dirs) - 10  # the earlier Fetch model's runs and a few with removed options
    old = json.loads((ROOT / "results/block_pusher_authors/logs/goalgail" / "config.json").read_text())
    assert old["schedule"] == "paper" and upgrade(old)["recipe"] == "paper" and upgrade(old)["recipe_version"] == 0
    with pytest.raises(RemovedOptionError, match="twin-q True"):
        upgrade(dict(old, twin_q=True), strict=True)


def test_paper_recipes_are_the_authors_launchers():
    # facts from the authors' launchers and logged variants (REFERENCE.md); the tuned recipes keep their own
    r = lambda env, algo, name="paper": recipes.resolve(env, name, ({"algo": algo},))  # noqa: E731
    fr = r("four_rooms", "goalgail")
    assert (fr.expert_replay_on, fr.expert_relabel_p, fr.eval_noise, fr.buffer_episodes * 300) == (True, 0.8, 0.15, 5_000_100)
    # their BC term: beta x 0.9 from the first iteration, averaged over 256 + 96 rows
    assert r("four_rooms", "bc_her").bc_beta == pytest.approx(0.1 * 0.9 * 96 / 352)
    assert r("fetch_pick_and_place", "bc_her").bc_beta == pytest.approx(1.0 * 0.9 * 96 / 352)
    assert r("fetch_stack_two", "bc_her").bc_beta == pytest.approx(1.0 * 0.9 * 96 / 352)
    # Pick & Place: only GAIL and goalGAIL had the 50-step flag to cut episodes at
    assert [r("fetch_pick_and_place", a).sample_window for a in ("goalgail", "gail", "her", "bc_her", "bc")] == [50, 50, 0, 0, 0]
    bp = [r("block_pusher", a) for a in ("goalgail", "gail", "her", "bc_her")]
    assert [c.train_success for c in bp] == ["exact", "stored", "exact", "exact"]
    assert [c.expert_replay_on for c in bp] == [True, True, False, True] and not bp[2].full_episodes
    for env, T in (("block_pusher", 100), ("fetch_pick_and_place", 100), ("fetch_stack_two", 150)):
        assert abs(r(env, "goalgail").buffer_episodes * T - 5e6) < T
        assert r(env, "goalgail", "tuned").buffer_episodes == 0  # 1e6 transitions
    assert r("fetch_pick_and_place", "her", "tuned").sample_window == 50
    # Stack Two: no window in the authors' launcher; the tuned goalGAIL samples the first 50 of 150 steps
    assert [r("fetch_stack_two", a).sample_window for a in ("goalgail", "her")] == [0, 0]
    assert [r("fetch_stack_two", a, "tuned").sample_window for a in ("goalgail", "gail", "her", "bc_her")] == [50, 0, 0, 0]
    assert r("fetch_pick_and_place", "bc_her", "tuned").bc_beta == 0.1
