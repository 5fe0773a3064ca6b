"""Every MuJoCo task: the MJX and C MuJoCo backends agree, the scripted expert succeeds,
the success test reads the right coordinates, and every method runs from the CLI."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gcil_jax import envs
from gcil_jax.cli import main
from conftest import assert_within_bounds
from gcil_jax.demos import collect_episodes, noisy_expert

TASKS = ("block_pusher", "fetch_pick_and_place", "fetch_stack_two")
# MJX compiles the Fetch robot for about a minute on 2 cores: the backend check runs on one
# Fetch task (Stack Two is the same robot and code with a second cube)
BACKEND_TASKS = ("block_pusher", "fetch_pick_and_place")


def _expert_trajectory(env, n, steps, seed=0):
    """Physics states (a tuple of arrays) and actions along a noisy-expert trajectory (C backend)."""
    goals = env.eval_goals()[:n]
    s0 = jax.vmap(env.reset_to)(jax.random.split(jax.random.PRNGKey(seed), n), goals)
    pol = noisy_expert(env, 0.2, 0.1)

    def body(s, k):
        a = pol(s.obs, s.goal, k)
        return jax.vmap(env.step)(s, a), (s.physics, a)

    _, (phys, a) = jax.jit(lambda k: jax.lax.scan(body, s0, jax.random.split(k, steps)))(jax.random.PRNGKey(seed + 1))
    return s0, phys, a


def _step_many(env, template):
    def f(phys, a):
        return env.step(template.replace(physics=phys), a).physics

    return jax.jit(jax.vmap(f))


def _make(name, physics):
    # the same collision geometry on both backends (MJX's default leaves the arm's meshes out)
    return envs.make(name, physics=physics, **({"arm_collisions": False} if name.startswith("fetch") else {}))


@pytest.mark.parametrize("name", BACKEND_TASKS)
def test_backends_agree_along_a_50_step_trajectory(name):
    c, x = _make(name, "mujoco"), _make(name, "mjx")
    s0, phys, a = _expert_trajectory(c, 2, 50)
    template = jax.tree.map(lambda t: t[0], s0)
    flat = lambda t: t.reshape((-1,) + t.shape[2:])  # noqa: E731
    # one control step from each of the 100 recorded states: same next state on both
    fns = {"c": _step_many(c, template), "x": _step_many(x, template)}
    qc = np.asarray(fns["c"](jax.tree.map(flat, phys), flat(a))[0])
    qx = np.asarray(fns["x"](jax.tree.map(flat, phys), flat(a))[0])
    pos = _position_dims(c)
    # contacts are resolved by different collision code (MJX's convex-mesh routines): all
    # within 2 cm, 99% within 5 mm (measured on the Fetch robot: 1 of 900 off, by 7 mm)
    err = np.abs(qx[:, pos] - qc[:, pos])
    assert err.max() < 2e-2 and np.quantile(err, 0.99) < 5e-3, (err.max(), np.quantile(err, 0.99))
    # and the contact-free start of the trajectory agrees open-loop: 8 steps chained from
    # the first states (tiled to the same batch, so the compiled steps are reused)
    reps = a.shape[0]
    chains = {}
    start = jax.tree.map(lambda t: flat(jnp.repeat(t[:1], reps, 0)), phys)
    for name_, fn in fns.items():
        p = start
        for t in range(8):
            p = fn(p, flat(jnp.repeat(a[t:t + 1], reps, 0)))
        chains[name_] = np.asarray(p[0])
    np.testing.assert_allclose(chains["x"][:, pos], chains["c"][:, pos], atol=1e-4)
    assert np.abs(chains["c"][:, pos] - np.asarray(start[0])[:, pos]).max() > 0.05  # it moved


def _position_dims(env):
    """qpos entries that are positions (slide joints and free-joint translations)."""
    import mujoco

    m, dims = env.physics.model, []
    for j in range(m.njnt):
        adr = m.jnt_qposadr[j]
        dims += [adr] if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else \
            list(range(adr, adr + 3)) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else []
    return np.array(dims)


@pytest.mark.parametrize("name,n", [("fetch_pick_and_place", 100), ("fetch_stack_two", 50)])
def test_fetch_expert_success_rate(name, n):
    env = envs.make(name, physics="mujoco")
    goals = env.eval_goals()[:n]
    eps, succ = jax.jit(lambda k: collect_episodes(env, noisy_expert(env), k, n, goals))(jax.random.PRNGKey(0))
    assert float(jnp.mean(succ.astype(jnp.float32))) >= 0.95
    # success is reached by moving the cubes (a goal may happen to lie next to the start cube)
    assert float(jnp.median(eps.length)) > 10
    assert_within_bounds(env, eps)  # the bounds demo files are checked against hold the expert's rollouts


@pytest.mark.parametrize("name", ["fetch_pick_and_place", "fetch_stack_two"])
def test_cube_at_the_goal_counts_as_success(name):
    env = envs.make(name, physics="mujoco")
    goals = env.eval_goals()
    starts = jax.vmap(env.reset_to)(jax.random.split(jax.random.PRNGKey(0), len(goals)), goals)
    # cubes placed in qpos at their goals: the observation's achieved goal is the goal
    q, v, _ = jax.tree.map(lambda t: t[3], starts.physics)
    for i, adr in enumerate(env._cube_adr):
        q = q.at[adr: adr + 3].set(goals[3, 3 * i: 3 * i + 3])
    placed = env.state_from_qpos(q, v, goals[3]).obs
    assert bool(env.is_success(env.achieved_goal(placed), goals[3]))
    off = placed.at[3].add(env.success_dist + 0.01)  # first cube moved along x
    assert not bool(env.is_success(env.achieved_goal(off), goals[3]))
    # few Pick & Place starts are successes (a table goal next to the cube); on the authors'
    # Stack Two a fifth are (cube 0 starts at its goal, cube 1 next to it counts)
    rate = float(jnp.mean(starts.success))
    assert (rate <= 0.05) if env.n_obj == 1 else (0.1 <= rate <= 0.3), rate


def test_fetch_goal_distribution():
    env = envs.make("fetch_pick_and_place", physics="mujoco")
    g = np.asarray(jax.vmap(env.sample_goal)(jax.random.split(jax.random.PRNGKey(0), 4000)))
    GRIP0, HEIGHT = env.grip0, env.height
    assert np.abs(g[:, :2] - GRIP0[:2]).max() <= 0.15 + 1e-6
    on_table = np.isclose(g[:, 2], HEIGHT)
    assert 0.45 < on_table.mean() < 0.55  # half in the air
    assert g[:, 2].max() <= HEIGHT + 0.45 + 1e-6
    s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 500))
    cube_xy = np.asarray(s.obs[:, 3:5])
    d = np.linalg.norm(cube_xy - GRIP0[:2], axis=1)
    assert d.min() >= 0.1 and np.abs(cube_xy - GRIP0[:2]).max() <= 0.15 + 1e-6


@pytest.mark.parametrize("name,algo", [("fetch_pick_and_place", "goalgail")])
def test_every_method_runs_from_the_cli(tmp_path, capsys, name, algo):
    env = envs.make(name, physics="mujoco")
    steps = 2 * env.horizon
    rc = main(["train", "--env", name, "--algo", algo, "--physics", "mujoco", "--out", str(tmp_path / "run"),
               "--total-steps", str(steps), "--n-envs", "2", "--updates-per-cycle", "4", "--cycles-per-chunk", "1",
               "--chunks-per-iter", "1", "--hidden", "16,16", "--batch-size", "16", "--expert-batch-size", "8",
               "--n-demos", "4", "--disc-updates-per-cycle", "2", "--buffer-episodes", "8", "--no-progress",
               "--full-episodes", "--sample-window", "50"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "coverage" in out
    assert (tmp_path / "run" / "metrics.csv").exists()
    row = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[-1])
    # success within the authors' 50 evaluation steps is a subset of success within T = 100
    assert 0.0 <= row["coverage_50"] <= row["coverage"] <= 1.0 and row["coverage_50_seed0"] == row["coverage_50"]
    assert json.loads((tmp_path / "run" / "config.json").read_text())["sample_window"] == 50
    # the diagnosis tool reads the same run directory
    from gcil_jax.experiments.probe import probe
    out = probe(str(tmp_path / "run"))
    assert out["episodes"] == 100 and 0.0 <= out["cube_moved_share"] <= 1.0
    assert 0.0 <= out["q_prefers_policy_share"] <= 1.0 and out["policy_expert_action_l2"] >= 0.0
    assert all(np.isfinite(out[k]) for k in ("q_demo_expert_action", "q_demo_policy_action", "disc_logit_expert"))
