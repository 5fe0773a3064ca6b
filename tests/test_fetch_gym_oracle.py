"""Our Fetch Pick & Place against gymnasium-robotics' ``FetchPickAndPlace-v4`` as the oracle:
from the same state, the same actions give the same gripper, cube and finger trajectories."""
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from gcil_jax import envs

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from gcil_jax.experiments.fetch_vs_gym import gym_fetch_env

STEPS = 60
TOL = 1e-5  # metres: float32 state (ours) against float64 (theirs); measured: under 1e-6 over 5 x 60 steps


@pytest.fixture(scope="module")
def both():
    ours = envs.make("fetch_pick_and_place", physics="mujoco")
    theirs = gym_fetch_env(max_episode_steps=1000)
    theirs.reset(seed=0)
    return ours, theirs


def _rollout(ours, theirs, key, policy, warmstart):
    """Start both at our reset state, act with ``policy(obs, goal, t)`` on our observation,
    return both observation trajectories (T + 1, 10).  ``warmstart``: their solver's warm
    start (on in their model, off in ours)."""
    m, d = theirs.model, theirs.data
    bit = int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    m.opt.disableflags = (m.opt.disableflags & ~bit) | (0 if warmstart else bit)
    s = ours.reset(key)
    theirs.reset(seed=0)
    d.qpos[:], d.qvel[:] = np.asarray(s.physics[0], np.float64), np.asarray(s.physics[1], np.float64)
    mujoco.mj_forward(m, d)
    theirs.goal = np.asarray(s.goal, np.float64)
    step = jax.jit(ours.step)
    o_ours, o_theirs = [np.asarray(s.obs)], [theirs._get_obs()["observation"][:10]]
    for t in range(STEPS):
        a = np.asarray(policy(s.obs, s.goal, t))
        s = step(s, jnp.asarray(a))
        o_ours.append(np.asarray(s.obs))
        o_theirs.append(theirs.step(a.astype(np.float64))[0]["observation"][:10])
    return np.array(o_ours), np.array(o_theirs)


def test_start_state_and_goal_sampler_are_theirs(both):
    ours, theirs = both
    np.testing.assert_allclose(ours.grip0, theirs.initial_gripper_xpos, atol=1e-4)
    np.testing.assert_allclose(ours.height, theirs.height_offset, atol=1e-4)
    assert ours.success_dist == theirs.distance_threshold and ours.act_dim == theirs.action_space.shape[0]
    assert np.isclose(ours.physics.model.opt.timestep * 20, theirs.dt)


@pytest.mark.parametrize("policy_name", ["expert", "random"])
def test_same_actions_same_trajectories(both, policy_name):
    ours, theirs = both
    expert = jax.jit(ours.expert_action)
    rng = np.random.default_rng(1)
    rand = rng.uniform(-1, 1, (STEPS, 4))
    policy = {"expert": lambda o, g, t: np.clip(np.asarray(expert(o, g)) + 0.1 * rand[t], -1, 1),
              "random": lambda o, g, t: rand[t]}[policy_name]
    mine, gym_ = _rollout(ours, theirs, jax.random.PRNGKey(3), policy, warmstart=True)
    err = np.abs(mine - gym_).max(0)
    assert err[:3].max() < TOL and err[3:6].max() < TOL and err[9] < TOL, err  # gripper, cube, finger
    moved = np.abs(mine[-1, :6] - mine[0, :6]).max()
    assert moved > 0.05  # the trajectory went somewhere
    if policy_name == "expert":  # a grasp and a carry: the cube left the table
        assert mine[:, 5].max() > ours.height + 0.02

