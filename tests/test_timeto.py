"""``gcil-jax bench --time-to``: per-seed time to a coverage level, and the authors' budget to
it read from their logs (REFERENCE.md's table is the oracle)."""
import dataclasses
import time

import pytest

from conftest import tiny
from gcil_jax import timeto
from gcil_jax.cli import main


def test_authors_budget_from_their_logs_and_the_paper():
    # REFERENCE.md: Four Rooms goalGAIL 0.51 / 0.71 / 0.81 after 1 / 2 / 3 iterations of 75k env
    # steps and 50k policy updates each
    assert timeto.authors_steps_to("four_rooms", "goalgail", 0.8) == (225_000, "the authors' logs, mean of 3 seeds")
    assert timeto.authors_steps_to("four_rooms", "goalgail", 0.7)[0] == 150_000
    assert timeto.authors_updates("four_rooms", "goalgail", 225_000) == 150_000
    assert timeto.authors_steps_to("four_rooms", "goalgail", 0.99)[0] is None
    # Block Pusher: the paper's figure; Pick & Place: 40 updates per 100-step rollout
    assert timeto.authors_steps_to("block_pusher", "goalgail", 0.77)[0] == 650_000
    assert timeto.authors_updates("fetch_pick_and_place", "goalgail", 1_200_000) == 480_000
    assert timeto.authors_steps_to("fetch_stack_two", "goalgail", 0.5) == (None, "no record")


def test_time_to_stops_when_every_seed_is_there_or_the_budget_is_spent():
    cfg = tiny(algo="her", seeds=2, total_steps=tiny().total_steps * 3)
    t0 = time.time()
    res = timeto.run(cfg, 1e-6, 3600, t0, log=lambda s: None)  # any coverage > 0 counts: the first evaluation
    first = res["rows"][0]
    assert res["status"] == "stopped" and len(res["rows"]) == 1
    for s in ("0", "1"):
        hit = res["per_seed"][s]
        if first[f"coverage_seed{s}"] > 0:
            assert hit["env_steps"] == first["env_steps"] and 0 < hit["seconds"] <= time.time() - t0
    res = timeto.run(cfg, 1.0, 1e-3, time.time(), log=lambda s: None)  # out of time after the first evaluation
    assert res["status"] == "stopped" and len(res["rows"]) == 1 and res["reached"] == "0/2" and res["median_s"] is None
    assert "not reached" in timeto.markdown(res) and "2 vmapped seeds (0-1)" in timeto.markdown(res)


def test_time_to_starts_at_the_given_seed():
    """--seed S: one seed's own command (seed S, its own demos), the recipe otherwise unchanged."""
    a, b = timeto.config_for("four_rooms", None, None, 1, 1, seed=3), timeto.config_for("four_rooms", None, None, 1, 1)
    assert (a.seed, b.seed) == (3, 0) and dataclasses.replace(a, seed=0) == b
    res = {"per_seed": {"3": None}, "target": 0.8, "env": "four_rooms", "algo": "goalgail", "recipe": "tuned",
           "reached": "0/1", "budget_s": 10.0,
           "authors": {"env_steps": None, "source": "no record"}}
    assert "seed 3, 0/1 reached" in timeto.markdown(res)


@pytest.mark.parametrize("argv,msg", [
    (["bench", "--time-to", "1.5"], "give a coverage in (0, 1]"),
    (["bench", "--time-to", "0.5", "--seeds", "1,2"], "give one seed count"),
    (["bench", "--time-to", "0.5", "--algo", "her,bc"], "takes one of"),
    (["bench", "--time-to", "0.5", "--budget-s", "0"], "positive number of seconds"),
    (["bench", "--time-to", "0.5", "--env", "four_rooms,block_pusher"], "one --env"),
    (["bench", "--time-to", "0.5", "--seed", "-1"], "seed must be in [0,"),  # the config's own range check
])
def test_bad_time_to_flags_are_one_line(argv, msg, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and msg in err


def test_a_float32_share_at_the_target_counts():
    import numpy as np

    row = {"coverage_seed0": float(np.float32(89) / np.float32(100)), "since_command_s": 5.0, "env_steps": 1, "updates": 2}
    assert row["coverage_seed0"] < 0.89  # what a float32 mean of 89 hits in 100 reads as
    assert timeto.first_hits([row], [0], 0.89)[0]["seconds"] == 5.0
    assert timeto.first_hits([row], [0], 0.8901) == {}
