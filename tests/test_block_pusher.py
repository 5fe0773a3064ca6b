"""Block Pusher on MuJoCo: both backends agree, the block moves only when pushed, the
scripted expert succeeds on both dynamics, and the task trains from the CLI (backend agreement:
test_mujoco_tasks.py)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gcil_jax import envs
from gcil_jax.envs.block_pusher import DYNAMICS, REACH, START, feasible
from gcil_jax import demos as dm
from gcil_jax.config import PUSHER_DYNAMICS, Config
from conftest import assert_within_bounds
from gcil_jax.demos import collect_episodes, noisy_expert


@pytest.fixture(scope="module")
def bp():
    return envs.make("block_pusher", physics="mujoco")  # default dynamics: authors


@pytest.fixture(scope="module")
def bp_light():
    return envs.make("block_pusher", physics="mujoco", dynamics="light")


@pytest.fixture(params=DYNAMICS)
def bp_any(request, bp, bp_light):
    return {"authors": bp, "light": bp_light}[request.param]


def _roll(env, actions, goals):
    """Open-loop rollout of ``actions (T, n, 2)`` from the start state; positions (T+1, n, 4)."""
    s0 = jax.vmap(env.reset_to)(jax.random.split(jax.random.PRNGKey(0), goals.shape[0]), goals)

    def body(s, a):
        s = jax.vmap(env.step)(s, a)
        return s, s.physics[0]

    _, q = jax.jit(lambda a: jax.lax.scan(body, s0, a))(actions)
    return np.concatenate([np.asarray(s0.physics[0])[None], np.asarray(q)], 0)


def test_callback_batches_nested_vmap_like_a_flat_loop(bp):
    # seeds x envs: the C callback sees both batch axes at once
    key = jax.random.PRNGKey(1)
    q = jnp.asarray(START) + 0.2 * jax.random.uniform(key, (2, 3, 4), minval=-1, maxval=1)
    v = jnp.zeros((2, 3, 4))
    u = jax.random.uniform(jax.random.fold_in(key, 1), (2, 3, 2), minval=-1, maxval=1)
    q2, v2 = jax.jit(jax.vmap(jax.vmap(bp.physics.step)))(q, v, u)
    for i in range(2):
        for j in range(3):
            qi, vi, _ = bp.physics.step_numpy(np.asarray(q[i, j]), np.asarray(v[i, j]), np.asarray(u[i, j]))
            np.testing.assert_allclose(np.asarray(q2[i, j]), qi, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(np.asarray(v2[i, j]), vi, rtol=1e-6, atol=1e-7)


def test_block_moves_only_when_pushed(bp_any):
    goals = jnp.zeros((2, 4))
    away = jnp.broadcast_to(jnp.array([[-1.0, 0.3], [0.0, 1.0]]), (40, 2, 2))  # never touches the block
    q = _roll(bp_any, away, goals)
    np.testing.assert_array_equal(q[:, :, 2:], np.broadcast_to(START[2:], q[:, :, 2:].shape))
    assert np.abs(q[-1, :, :2]).max() > 3.0  # the agent did move
    push = jnp.broadcast_to(jnp.array([[1.0, 0.0]]), (20, 1, 2))  # straight into the block
    q = _roll(bp_any, push, jnp.zeros((1, 4)))
    assert q[-1, 0, 2] > START[2] + 0.5
    assert abs(q[-1, 0, 3]) < 0.05
    # and the agent never passes through the block (the authors' agent sinks in up to ~0.05)
    assert (q[:, 0, 2] - q[:, 0, 0] > REACH - 0.08).all()


@pytest.mark.parametrize("dynamics,free,push", [("light", (0.10, 0.16), (0.08, 0.12)),
                                                ("authors", (0.19, 0.21), (0.035, 0.07))])
def test_step_lengths_of_each_dynamics(bp, bp_light, dynamics, free, push):
    # free space: light lags its 0.2 target (~0.13 per step); authors arrives, as the authors'
    # servo loop did.  Sustained full push: the authors' block creeps ~0.057 per step (their
    # model measured in MuJoCo 4), the light one ~0.10.
    env = {"light": bp_light, "authors": bp}[dynamics]
    q = _roll(env, jnp.broadcast_to(jnp.array([[1.0, 0.0]]), (14, 1, 2)), jnp.zeros((1, 4)))[:, 0]
    contact = int(np.argmax(q[:, 2] > START[2] + 1e-3))  # first step the block has moved
    assert contact >= 3
    free_step = np.diff(q[:contact - 1, 0]).mean()  # steps before the agent reaches the block
    push_step = (q[-1, 2] - q[contact + 1, 2]) / (len(q) - 1 - (contact + 1))
    assert free[0] < free_step < free[1], free_step
    assert push[0] < push_step < push[1], push_step


def test_dynamics_names_match_the_config(bp):
    assert tuple(PUSHER_DYNAMICS) == tuple(DYNAMICS)
    assert bp.dynamics == Config().pusher_dynamics == "authors"  # env and CLI defaults agree
    # a run saved before the option existed trained on the light model and resumes on it
    assert Config.from_dict({"env": "block_pusher"}).pusher_dynamics == "light"
    with pytest.raises(ValueError, match="dynamics"):
        envs.make("block_pusher", physics="mujoco", dynamics="heavy")


def test_demos_of_one_dynamics_refuse_the_other(tmp_path, bp, bp_light):
    eps = dm.generate(bp, 2, seed=0)
    dm.save(str(tmp_path / "a.npz"), bp, eps)
    dm.load(str(tmp_path / "a.npz"), bp)  # loads into its own dynamics
    with pytest.raises(dm.DemoFileError, match="pusher-dynamics"):
        dm.load(str(tmp_path / "a.npz"), bp_light)


def test_goals_are_feasible_and_success_tests(bp):
    g = jax.vmap(bp.sample_goal)(jax.random.split(jax.random.PRNGKey(0), 2000))
    assert bool(feasible(g).all()) and float(jnp.abs(g).max()) <= 1.0
    ev = bp.eval_goals()
    assert ev.shape == (300, 4) and bool(feasible(ev).all())
    ag = jnp.array([0.5, 0.5, -0.5, -0.5])
    assert not bool(bp.is_success(ag, ag + jnp.array([0.25, 0.0, 0.0, 0.25])))  # 4-D distance 0.35
    assert bool(bp.is_success(ag, ag + jnp.array([0.15, 0.0, 0.0, 0.15])))
    # coverage reads the block only
    assert bool(bp.coverage_success(ag, ag + jnp.array([0.1, 0.1, 2.0, 2.0])))
    assert not bool(bp.coverage_success(ag, ag + jnp.array([0.3, 0.1, 0.0, 0.0])))


def test_expert_success_rate(bp_any):
    goals = bp_any.eval_goals()[:100]
    eps, succ = jax.jit(lambda k: collect_episodes(bp_any, noisy_expert(bp_any), k, 100, goals))(jax.random.PRNGKey(0))
    rate = float(jnp.mean(succ.astype(jnp.float32)))
    assert rate >= 0.95, rate
    assert_within_bounds(bp_any, eps)


def test_second_success_test_matches_a_numpy_reference(bp):
    # collect_episodes(also_fn=...) tracks "held at any step" inside the scan; check it
    # against the recorded trajectory, for the expert and for a random policy
    goals = bp.eval_goals()[:24]
    rand = lambda o, g, k: jax.random.uniform(k, (o.shape[0], 2), minval=-1, maxval=1)
    for policy in (noisy_expert(bp), rand):
        eps, cov, full = jax.jit(lambda k: collect_episodes(bp, policy, k, 24, goals, bp.coverage_success,
                                                            bp.is_success))(jax.random.PRNGKey(3))
        ag, g = np.asarray(eps.ag[:, 1:]), np.asarray(goals)[:, None]
        ref_full = (np.linalg.norm(ag - g, axis=-1) < 0.3).any(1)
        ref_cov = (np.linalg.norm(ag[..., :2] - g[..., :2], axis=-1) < 0.3).any(1)
        np.testing.assert_array_equal(np.asarray(full), ref_full)
        np.testing.assert_array_equal(np.asarray(cov), ref_cov)
        assert not (np.asarray(full) & ~np.asarray(cov)).any()  # the whole goal implies the block's
    assert ref_full.mean() < 0.5  # the random policy reaches few whole goals


def test_trains_and_logs_both_coverages(tmp_path, capsys):
    import json

    from gcil_jax.cli import main

    rc = main(["train", "--env", "block_pusher", "--pusher-dynamics", "light", "--physics", "mujoco",
               "--out", str(tmp_path / "run"), "--total-steps", "200", "--n-envs", "2", "--updates-per-cycle", "4",
               "--cycles-per-chunk", "1", "--chunks-per-iter", "1", "--hidden", "16,16", "--batch-size", "16",
               "--expert-batch-size", "8", "--n-demos", "4", "--disc-updates-per-cycle", "2",
               "--buffer-episodes", "8", "--no-progress"])
    assert rc == 0
    row = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[-1])
    assert 0.0 <= row["goal_coverage"] <= row["coverage"] <= 1.0
    assert row["goal_coverage_seed0"] == row["goal_coverage"]
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["pusher_dynamics"] == "light"
    # the restored checkpoint evaluates to the same numbers (same keys, same policy)
    capsys.readouterr()
    assert main(["eval", str(tmp_path / "run")]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert (ev["coverage"], ev["goal_coverage"]) == (row["coverage"], row["goal_coverage"])
    assert ev["goal_coverage_per_seed"] == {"0": row["goal_coverage"]}
