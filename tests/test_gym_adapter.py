"""The Gymnasium adapter: a valid goal-env for every task, same dynamics as the trainer."""
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env  # gymnasium is in the test extra

from gcil_jax import envs
from gcil_jax.envs.gym_adapter import make


@pytest.mark.parametrize("name", sorted(envs.REGISTRY))
def test_registered_ids_pass_gymnasium_env_checker_and_render(name):
    import gymnasium
    import gcil_jax

    assert set(gcil_jax.GYM_IDS) == set(envs.REGISTRY)
    env = gymnasium.make(gcil_jax.GYM_IDS[name], render_mode="rgb_array")
    check_env(env.unwrapped)  # the render check included
    obs, _ = env.reset(seed=0)
    lo, hi = env.unwrapped.task.bounds()["obs"]
    np.testing.assert_array_equal(env.observation_space["observation"].low, lo)
    assert np.isfinite(lo).any() and obs["observation"] in env.observation_space["observation"]
    frame = env.render()
    assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5  # a picture, not a blank
    env.close()


@pytest.mark.parametrize("name", sorted(envs.REGISTRY))
def test_steps_like_the_task_and_rewards_vectorise(name):
    env = make(name)
    task = env.task
    goal = np.asarray(task.eval_goals()[0])
    obs, _ = env.reset(seed=0, options={"goal": goal})
    np.testing.assert_allclose(obs["desired_goal"], goal)
    s = env._state  # the adapter's start state (its key comes from the seeded np_random)
    np.testing.assert_allclose(obs["observation"], np.asarray(s.obs))
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(-1, 1, task.act_dim).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        s = task.step(s, jnp.asarray(a))
        np.testing.assert_allclose(obs["observation"], np.asarray(s.obs), atol=1e-6)
        assert r == float(term) == float(info["is_success"])
    ag = np.stack([obs["achieved_goal"], goal, goal + 5.0])
    r = env.compute_reward(ag, np.broadcast_to(goal, ag.shape), None)
    assert r.shape == (3,)
    np.testing.assert_array_equal(r, np.asarray(task.is_success(jnp.asarray(ag), jnp.asarray(goal)), np.float32))
    assert r[1] == 1.0 and r[2] == 0.0
    np.testing.assert_array_equal(env.compute_terminated(ag, np.broadcast_to(goal, ag.shape), None), r == 1.0)
    assert env.compute_truncated(ag, goal, None).tolist() == [False] * 3


def test_terminates_at_the_goal_and_truncates_at_the_horizon():
    """Four Rooms, against its geometry: the expert's episode ends (reward 1) on the first step
    within SUCCESS_DIST of the goal, and standing still ends by truncation exactly at T."""
    from gcil_jax.envs.four_rooms import SUCCESS_DIST

    env = make("four_rooms")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.task.act_dim, np.float32))
    goal = np.asarray(env.task.eval_goals()[-1])
    obs, _ = env.reset(seed=1, options={"goal": goal})
    assert np.linalg.norm(obs["achieved_goal"] - goal) >= SUCCESS_DIST  # a goal away from the start
    for t in range(1, env.task.horizon + 1):
        a = np.asarray(env.task.expert_action(jnp.asarray(obs["observation"]), jnp.asarray(goal)), np.float32)
        obs, r, term, trunc, info = env.step(a)
        near = np.linalg.norm(obs["achieved_goal"] - goal) < SUCCESS_DIST
        assert term == near and r == float(near) and info["is_success"] == near and not trunc
        if term:
            break
    assert term, "the scripted expert reaches an evaluation goal within the horizon"
    obs, _ = env.reset(seed=2, options={"goal": goal})
    for t in range(1, env.task.horizon + 1):
        obs, r, term, trunc, _ = env.step(np.zeros(env.task.act_dim, np.float32))
        assert r == 0.0 and not term and trunc == (t == env.task.horizon)
