"""The Gymnasium adapter: a valid goal-env for every task, same dynamics as the trainer."""
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env  # gymnasium is in the test extra

import envs
from envs.gym_adapter import make


@pytest.mark.parametrize("name", sorted(envs.REGISTRY))
def test_passes_gymnasium_env_checker(name):
    check_env(make(name), skip_render_check=True)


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
