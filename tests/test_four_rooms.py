"""Four Rooms against its geometry (REFERENCE.md) and the expert against success rates."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gcil_jax.envs import auto_reset_step
from gcil_jax.envs import four_rooms as fr


def test_grid_has_488_free_cells_and_four_doors():
    assert fr.WALLS.shape == (25, 25)
    assert (~fr.WALLS).sum() == 488 == fr.FREE_CENTRES.shape[0]
    # outer ring is wall, interior is 23 x 23 = [-19, 3] centres
    assert fr.WALLS[0].all() and fr.WALLS[-1].all() and fr.WALLS[:, 0].all() and fr.WALLS[:, -1].all()
    assert fr.FREE_CENTRES.min() == -19 and fr.FREE_CENTRES.max() == 3
    # the inner walls at x = -8 and y = -8 are open exactly at the four door cells
    openings = {tuple(c) for c in fr.FREE_CENTRES if c[0] == -8 or c[1] == -8}
    assert openings == {(-14.0, -8.0), (-2.0, -8.0), (-8.0, -14.0), (-8.0, -2.0)}
    # each room has 11 x 11 free cells
    for sx in (1, -1):
        for sy in (1, -1):
            room = [c for c in fr.FREE_CENTRES if (c[0] + 8) * sx > 0 and (c[1] + 8) * sy > 0]
            assert len(room) == 121


def test_start_cell_and_goal_space(env):
    s = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(s.obs, [0.0, 0.0])
    assert not bool(fr.in_wall(s.obs))
    goals = jax.vmap(env.sample_goal)(jax.random.split(jax.random.PRNGKey(1), 2000))
    assert not bool(fr.in_wall(goals).any())
    assert float(goals.min()) >= -19.5 and float(goals.max()) <= 3.5
    # goals spread over all four rooms
    quads = {(bool(x > -8), bool(y > -8)) for x, y in np.asarray(goals)}
    assert len(quads) == 4


@pytest.mark.parametrize("walls", ["refuse", "slide"])
def test_walls_block_moves(walls):
    env = fr.FourRooms(walls=walls)
    # right next to the inner wall x = -8 (its face is at x = -7.5), moving straight into it goes nowhere
    s = env.reset_to(None, jnp.zeros(2)).replace(obs=jnp.array([-7.3, 0.0]))
    s2 = env.step(s, jnp.array([-1.0, 0.0]))
    np.testing.assert_allclose(s2.obs, [-7.3, 0.0])
    # moving away is allowed and moves by 0.2 per unit action
    s3 = env.step(s, jnp.array([1.0, 0.5]))
    np.testing.assert_allclose(s3.obs, [-7.1, 0.1], atol=1e-6)
    # actions are clipped to [-1, 1]
    s4 = env.step(s, jnp.array([10.0, 0.0]))
    np.testing.assert_allclose(s4.obs, [-7.1, 0.0], atol=1e-6)
    # the outer wall blocks too
    s5 = env.step(s.replace(obs=jnp.array([3.3, 3.3])), jnp.array([1.0, 1.0]))
    np.testing.assert_allclose(s5.obs, [3.3, 3.3])


def test_every_door_passes(env):
    for d in fr.DOORS:
        axis = 0 if d[0] == -8 else 1  # direction across the wall
        for sign in (1.0, -1.0):
            start = d.copy()
            start[axis] += sign * 1.0
            s = env.reset_to(None, jnp.zeros(2)).replace(obs=jnp.asarray(start))
            a = np.zeros(2, np.float32)
            a[axis] = -sign
            for _ in range(10):
                s = env.step(s, jnp.asarray(a))
            assert (np.asarray(s.obs)[axis] - d[axis]) * sign < -0.9, (d, sign, s.obs)
        # one cell beside the door the wall is closed
        start = d.copy()
        start[1 - axis] += 1.0
        start[axis] += 1.0
        s = env.reset_to(None, jnp.zeros(2)).replace(obs=jnp.asarray(start))
        a = np.zeros(2, np.float32)
        a[axis] = -1.0
        for _ in range(10):
            s = env.step(s, jnp.asarray(a))
        assert (np.asarray(s.obs)[axis] - d[axis]) > 0.5


def test_success_radius(env):
    g = jnp.array([0.0, 0.0])
    assert bool(env.is_success(jnp.array([0.99, 0.0]), g))
    assert not bool(env.is_success(jnp.array([1.01, 0.0]), g))
    assert bool(env.is_success(jnp.array([0.7, 0.7]), g))
    assert not bool(env.is_success(jnp.array([0.71, 0.71]), g))
    assert env.horizon == 300 and abs(env.gamma - (1 - 1 / 300)) < 1e-9


def test_auto_reset_draws_fresh_goals(env):
    key = jax.random.PRNGKey(3)
    s = env.reset(key)
    goals = [np.asarray(s.goal)]
    step = jax.jit(lambda s, k: auto_reset_step(env, s, jnp.zeros(2), k))  # 900 eager steps took 25 s
    for i in range(3 * env.horizon):
        k = jax.random.fold_in(key, i)
        s = step(s, k)
        if int(s.t) == 0:
            goals.append(np.asarray(s.goal))
    assert len(goals) == 4
    assert len({tuple(g) for g in goals}) == 4


def test_expert_reaches_eval_goals(env):
    from gcil_jax.demos import collect_episodes, noisy_expert

    goals = env.eval_goals()
    assert goals.shape == (488, 2)
    eps, succ = jax.jit(lambda k: collect_episodes(env, noisy_expert(env), k, 488, goals))(jax.random.PRNGKey(0))
    assert float(succ.mean()) >= 0.99
    # the map's bounds (demo files are checked against them) hold the expert's and a random walk's states,
    # and are tight: the expert reaches within 1 of every side
    from conftest import assert_within_bounds

    assert_within_bounds(env, eps)
    walk, _ = jax.jit(lambda k: collect_episodes(env, noisy_expert(env, eps=1.0), k, 64))(jax.random.PRNGKey(1))
    assert_within_bounds(env, walk)
    lo, hi = env.bounds()["obs"]
    assert (np.asarray(eps.obs).min(axis=(0, 1)) < lo + 1).all() and (np.asarray(eps.obs).max(axis=(0, 1)) > hi - 1).all()


def test_slide_walls_keep_the_free_axis():
    env = fr.FourRooms(walls="slide")
    s = env.reset_to(None, jnp.zeros(2)).replace(obs=jnp.array([-7.3, 0.0]))
    s2 = env.step(s, jnp.array([-1.0, 1.0]))  # into the wall on x, free on y
    np.testing.assert_allclose(s2.obs, [-7.3, 0.2], atol=1e-6)
    s3 = env.step(s.replace(obs=jnp.array([3.3, 3.3])), jnp.array([1.0, 1.0]))  # corner: stays
    np.testing.assert_allclose(s3.obs, [3.3, 3.3])
    refuse = fr.FourRooms(walls="refuse")
    np.testing.assert_allclose(refuse.step(s, jnp.array([-1.0, 1.0])).obs, [-7.3, 0.0])
    assert (refuse.version, env.version, fr.FourRooms().walls) == (1, 2, "slide")  # the trainer's default


def test_regions_are_four_rooms_of_121_cells_and_four_doors():
    from gcil_jax.envs.four_rooms import FREE_CENTRES, REGION_NAMES, region_of

    counts = np.bincount(region_of(FREE_CENTRES), minlength=len(REGION_NAMES))
    assert counts.tolist() == [121, 1] * 4
    assert region_of(np.array([[0.0, 0.0], [-14.0, -14.0], [-8.0, -2.0]])).tolist() == [0, 4, 1]
