"""The Brax adapter: the task's dynamics behind ``brax.envs.base.Env``, fresh goals at reset."""
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers import training
from brax.envs.wrappers.training import VmapWrapper

from gcil_jax.envs.brax_adapter import make, wrap_for_training


def _rollout(wrapped, n, steps, act_dim, seed=0):
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(seed), n))
    step = jax.jit(wrapped.step)
    goals, dones = [np.asarray(state.pipeline_state.goal)], []
    for _ in range(steps):
        state = step(state, jnp.zeros((n, act_dim)))
        goals.append(np.asarray(state.pipeline_state.goal))
        dones.append(np.asarray(state.done))
    return np.stack(goals), np.stack(dones)


def test_fresh_goal_at_every_reset_unlike_brax_default():
    env = make("four_rooms")
    assert (env.observation_size, env.action_size) == (env.task.obs_dim + env.task.goal_dim, env.task.act_dim)
    goals, dones = _rollout(wrap_for_training(env, episode_length=5), 8, 15, env.action_size)
    # zero actions never reach a random goal here: every episode runs its 5 steps
    np.testing.assert_array_equal(dones, np.tile((np.arange(1, 16) % 5 == 0)[:, None], (1, 8)).astype(np.float32))
    for t in range(15):  # the goal is fixed within an episode and new in every slot after each reset
        changed = np.abs(goals[t + 1] - goals[t]).max(-1) > 1e-6
        np.testing.assert_array_equal(changed, dones[t].astype(bool))
    # Brax's own AutoResetWrapper restarts each slot at its first state: the same goal forever
    same, _ = _rollout(training.wrap(env, episode_length=5), 8, 15, env.action_size)
    np.testing.assert_array_equal(same, np.broadcast_to(same[0], same.shape))


def test_steps_like_the_task_and_terminates_at_the_goal():
    """Block Pusher on the C backend under Brax's vmap: the same states as the task's own
    vmapped step, reward = the task's success test, done at success."""
    env = make("block_pusher")
    task, n = env.task, 4
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    start = jax.vmap(task.reset)(keys)
    # slot 0's goal is where it already is: success (reward 1, done) on the first step of a zero action
    goal = start.goal.at[0].set(task.achieved_goal(start.obs[0]))
    start = jax.vmap(task.reset_to)(keys, goal)
    v = VmapWrapper(env)
    state = jax.jit(v.reset)(keys).replace(pipeline_state=start, obs=jnp.concatenate([start.obs, goal], -1))
    step, ref_step = jax.jit(v.step), jax.jit(jax.vmap(task.step))
    actions = jax.random.uniform(jax.random.PRNGKey(2), (10, n, task.act_dim), minval=-1, maxval=1)
    actions = actions.at[0, 0].set(0.0)
    ref = start
    for t in range(10):
        state, ref = step(state, actions[t]), ref_step(ref, actions[t])
        np.testing.assert_allclose(np.asarray(state.pipeline_state.obs), np.asarray(ref.obs), atol=1e-6)
        np.testing.assert_allclose(np.asarray(state.obs), np.concatenate([ref.obs, ref.goal], -1), atol=1e-6)
        success = np.asarray(task.is_success(task.achieved_goal(ref.obs), ref.goal), np.float32)
        np.testing.assert_array_equal(np.asarray(state.reward), success)
        np.testing.assert_array_equal(np.asarray(state.done), success)
        np.testing.assert_array_equal(np.asarray(state.metrics["success"]), success)
        if t == 0:
            assert success[0] == 1.0
