"""Learner sanity: TD error and BC loss fall; expert relabeling helps BC reach demo states."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from conftest import tiny
from gcil_jax.config import Config
from gcil_jax import buffer as rb
from gcil_jax.demos import collect_episodes, noisy_expert
from gcil_jax.losses import critic_loss
from gcil_jax.train import make_train


def _one_seed(learner):
    return jax.tree.map(lambda x: x[0], learner)


def test_td_error_falls_on_a_fixed_batch(env):
    cfg = tiny(hidden=(64, 64), critic_lr=1e-3)
    fns = make_train(cfg, env, None)
    L = _one_seed(fns.init(jnp.arange(1)))
    eps, _ = collect_episodes(env, noisy_expert(env, 0.5, 0.5), jax.random.PRNGKey(0), 8)
    batch = rb.sample(rb.add(rb.init(8, env.horizon, 2, 2, 2), eps), jax.random.PRNGKey(1), 256, 0.8)
    reward = env.is_success(batch.next_ag, batch.goal).astype(jnp.float32)
    tx = optax.adam(1e-3)

    def loss(p):
        return critic_loss(p, L.target_actor, L.target_critic, fns.nets, L.norm, batch, reward,
                           env.gamma * (1.0 - reward), 0.0, 1.0)[0]

    @jax.jit
    def step(p, s):
        v, g = jax.value_and_grad(loss)(p)
        u, s = tx.update(g, s, p)
        return optax.apply_updates(p, u), s, v

    p, s = L.critic, tx.init(L.critic)
    first = float(loss(p))
    for _ in range(300):
        p, s, v = step(p, s)
    assert float(loss(p)) < 0.2 * first


def _train_bc(env, demos, relabel: bool, updates: int):
    cfg = tiny(algo="bc", hidden=(128, 128), actor_lr=1e-3, updates_per_cycle=250, cycles_per_chunk=4,
               expert_batch_size=128, expert_relabel=relabel)
    fns = make_train(cfg, env, demos)
    L = fns.init(jnp.arange(1))
    first = None
    for _ in range(updates // 1000):
        L, info = fns.chunk(L)
        first = float(info["bc_loss"][0]) if first is None else first
    return fns, L, first, float(info["bc_loss"][0])


@pytest.fixture(scope="module")
def refuse_walls():
    """Four Rooms with ``refuse`` walls and its own demos: a policy that leaves the demos'
    paths gets stuck against a wall there, so what relabeling adds shows most clearly (on
    the default ``slide`` walls this test measured 0.68 without and 0.75 with)."""
    from gcil_jax.envs.four_rooms import FourRooms
    from gcil_jax import demos as dm

    env = FourRooms(walls="refuse")
    return env, dm.generate(env, 20, seed=0)


def test_bc_loss_falls_and_expert_relabeling_reaches_more_demo_states(refuse_walls):
    env, demos = refuse_walls
    # goals: states the demonstrations visited on their way (a quarter, half, three quarters)
    L = np.asarray(demos.length)
    idx = np.concatenate([L // 4, L // 2, (3 * L) // 4])
    ep = np.tile(np.arange(L.shape[0]), 3)
    keep = idx >= 5
    goals = jnp.asarray(np.asarray(demos.ag)[ep[keep], idx[keep]])
    rates = {}
    for relabel in (False, True):
        fns, learner, first, last = _train_bc(env, demos, relabel, 3000)
        assert last < 0.5 * first, (relabel, first, last)
        one = _one_seed(learner)
        pol = lambda o, g, k: fns.policy(one, o, g)
        _, succ = collect_episodes(env, pol, jax.random.PRNGKey(0), goals.shape[0], goals)
        rates[relabel] = float(succ.mean())
    print(rates)
    assert rates[True] > rates[False] + 0.1, rates


def test_goal_normaliser_fed_desired_goals_matches_a_weighted_numpy_oracle():
    """--goal-norm desired: each episode's goal counted once per stored transition;
    achieved: every achieved goal of the episode plus its goal.  Observations either way."""
    from gcil_jax.networks import Normalizer
    from gcil_jax.rollout import fold_episodes

    rng = np.random.default_rng(0)
    n, T = 5, 7
    obs = rng.normal(size=(n, T + 1, 2)).astype(np.float32)
    goal = rng.normal(loc=3.0, size=(n, 2)).astype(np.float32)
    length = np.array([7, 3, 1, 5, 2])
    eps = rb.Episodes(obs=jnp.asarray(obs), ag=jnp.asarray(obs), actions=jnp.zeros((n, T, 2)),
                      goal=jnp.asarray(goal), length=jnp.asarray(length))
    norm0 = Normalizer.create(2, 2)
    want_g = np.repeat(goal, length, axis=0)  # one row per stored transition
    got = fold_episodes(norm0, eps, desired_goals=True)
    np.testing.assert_allclose(got.goal.mean, want_g.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(got.goal.var, want_g.var(0), rtol=1e-3, atol=1e-3)
    ach = np.concatenate([np.concatenate([obs[i, :length[i] + 1], goal[i:i + 1]]) for i in range(n)])
    got_a = fold_episodes(norm0, eps, desired_goals=False)
    np.testing.assert_allclose(got_a.goal.mean, ach.mean(0), rtol=1e-4, atol=1e-4)
    states = np.concatenate([obs[i, :length[i] + 1] for i in range(n)])
    for g in (got, got_a):
        np.testing.assert_allclose(g.obs.mean, states.mean(0), rtol=1e-4, atol=1e-4)


def test_weight_inits_are_the_named_ones():
    """--net-init / --disc-init: orthogonal kernels have orthonormal columns, glorot stays
    within its uniform limit, lecun (flax's default) is the same as before."""
    from gcil_jax.networks import Discriminator

    x = jnp.zeros((1, 6))
    k = jax.random.PRNGKey(0)
    orth = Discriminator(hidden=(32, 32), weight_init="orthogonal").init(k, x)["params"]
    W = np.asarray(orth["MLP_0"]["Dense_1"]["kernel"])  # 32 x 32
    np.testing.assert_allclose(W.T @ W, np.eye(32), atol=1e-4)
    glo = Discriminator(hidden=(32, 32), weight_init="glorot").init(k, x)["params"]
    W0 = np.asarray(glo["MLP_0"]["Dense_0"]["kernel"])  # 6 x 32
    lim = np.sqrt(6.0 / (6 + 32))
    assert np.abs(W0).max() <= lim and np.abs(W0).max() > 0.8 * lim
    lec = Discriminator(hidden=(32, 32)).init(k, x)["params"]
    assert jax.tree.structure(lec) == jax.tree.structure(orth)  # same parameter names: old checkpoints load
    L0 = np.asarray(lec["MLP_0"]["Dense_0"]["kernel"])
    assert abs(L0.std() - 1 / np.sqrt(6)) < 0.2 / np.sqrt(6)  # lecun normal: variance 1 / fan_in
    assert not np.allclose(W0, L0)


def test_q_filter_keeps_bc_only_where_the_expert_action_beats_the_policy():
    """Stand-in nets (pi = params, Q = -|a - a*|^2): the Q-filtered BC term, and the actor's Q term,
    against their definitions computed in NumPy."""
    from gcil_jax.losses import Nets, actor_loss
    from gcil_jax.networks import Normalizer

    rng = np.random.default_rng(0)
    n, od, gd, ad = 12, 3, 2, 2
    best = np.array([0.5, -0.5], np.float32)  # the critic's favourite action
    nets = Nets(actor=lambda p, o, g: jnp.broadcast_to(p, o.shape[:-1] + (ad,)),
                critic=lambda p, o, g, a: -jnp.sum((a - best) ** 2, -1), norm_clip=5.0)
    pi = jnp.asarray([0.2, -0.2], jnp.float32)
    exp_a = rng.uniform(-1, 1, (n, ad)).astype(np.float32)
    mk = lambda a: rb.Transition(obs=jnp.asarray(rng.normal(size=(n, od)), jnp.float32), action=jnp.asarray(a),
                                 next_obs=jnp.zeros((n, od)), ag=jnp.zeros((n, gd)), next_ag=jnp.zeros((n, gd)),
                                 goal=jnp.zeros((n, gd)), relabeled=jnp.zeros((n,), bool))
    batch, expert = mk(np.zeros((n, ad), np.float32)), mk(exp_a)
    norm = Normalizer.create(od, gd)
    q = lambda a: -np.sum((a - best) ** 2, -1)
    keep = q(exp_a) > q(np.asarray(pi))
    assert 0 < keep.sum() < n  # both kinds of rows present
    err = np.sum((np.asarray(pi) - exp_a) ** 2, -1)
    for q_filter, bc_want in ((True, err[keep].mean()), (False, err.mean())):
        loss, info = actor_loss(pi, None, nets, norm, batch, expert, jnp.asarray(0.5), q_filter)
        np.testing.assert_allclose(float(info["bc_loss"]), bc_want, rtol=1e-5)
        np.testing.assert_allclose(float(info["actor_q_loss"]), -q(np.asarray(pi)), rtol=1e-5)
        np.testing.assert_allclose(float(loss), -q(np.asarray(pi)) + 0.5 * bc_want, rtol=1e-5)
        if q_filter:
            np.testing.assert_allclose(float(info["q_filter_frac"]), keep.mean(), rtol=1e-6)


def test_the_discriminator_rate_decays_over_its_own_updates_only_when_asked(env):
    from gcil_jax.learner import lr_schedule

    # the tiny run: 2 iterations x 2 chunks x 2 cycles, 4 policy and 2 discriminator updates per cycle
    cfg = tiny(algo="goalgail", lr_decay="linear", lr_final=0.1, disc_updates_per_cycle=2)
    n_policy, n_disc = 2 * 2 * 2 * 4, 2 * 2 * 2 * 2
    assert lr_schedule(cfg, env, 1e-3, disc=True) == 1e-3  # off: constant, whatever lr-decay says
    pol = lr_schedule(cfg, env, 1e-3)
    on = lr_schedule(tiny(algo="goalgail", lr_decay="linear", lr_final=0.1, disc_lr_decay=True), env, 1e-3, disc=True)
    for f, n in ((pol, n_policy), (on, n_disc)):
        np.testing.assert_allclose([float(f(0)), float(f(n // 2)), float(f(n))], [1e-3, 0.55e-3, 1e-4], rtol=1e-6)
    assert lr_schedule(tiny(lr_decay="none", disc_lr_decay=True), env, 1e-3, disc=True) == 1e-3


@pytest.mark.parametrize("task", ["four_rooms", "block_pusher", "fetch_stack_two"])
def test_relative_goal_input_is_the_goal_minus_the_achieved_goal(task):
    """--goal-input relative: the normalised goal is [normalised g, (g - achieved(s)) / std_g],
    against NumPy, with the achieved goal read by the task's own ``achieved_goal``."""
    from gcil_jax import envs
    from gcil_jax.learner import achieved_index, make_normalizer

    env = envs.make(task)
    cfg = Config(env=task, goal_input="relative")
    rel = achieved_index(env)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(5, env.obs_dim)).astype(np.float32)
    goal = rng.normal(size=(5, env.goal_dim)).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(env.achieved_goal(jnp.asarray(obs))), obs[:, list(rel)])
    norm = make_normalizer(cfg, env)
    stats = rng.normal(size=(50, env.goal_dim)).astype(np.float32) * 3 + 1
    norm = norm.replace(goal=norm.goal.update(jnp.asarray(stats)))
    o, g = norm(jnp.asarray(obs), jnp.asarray(goal), 5.0)
    assert g.shape == (5, norm.goal_width) == (5, 2 * env.goal_dim)
    mean, var = np.asarray(norm.goal.mean), np.asarray(norm.goal.var)
    np.testing.assert_allclose(np.asarray(g[:, :env.goal_dim]), np.clip((goal - mean) / np.sqrt(var), -5, 5), atol=1e-5)
    want = np.clip((goal - obs[:, list(rel)]) / np.sqrt(var), -5, 5)
    np.testing.assert_allclose(np.asarray(g[:, env.goal_dim:]), want, atol=1e-5)
    o_abs, g_abs = make_normalizer(Config(env=task), env).replace(goal=norm.goal)(jnp.asarray(obs), jnp.asarray(goal), 5.0)
    np.testing.assert_array_equal(np.asarray(g_abs), np.asarray(g[:, :env.goal_dim]))  # absolute: the first half only


def test_greedy_envs_act_without_exploration(env):
    """--greedy-envs K: the first K envs of a rollout take the policy's own action, the others
    explore; more greedy envs than envs is refused."""
    from gcil_jax.learner import act
    from gcil_jax.rollout import explore

    cfg = tiny(n_envs=3, greedy_envs=2, noise_eps=0.5, random_eps=0.5)
    fns = make_train(cfg, env, None)
    one = jax.tree.map(lambda x: x[0], fns.init(jax.random.PRNGKey(0)))
    s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 3))
    want = np.asarray(act(fns.nets, one, s.obs, s.goal))
    for k in range(3):
        key = jax.random.PRNGKey(10 + k)
        got = np.asarray(explore(cfg, fns.nets, one, s.obs, s.goal, key))
        np.testing.assert_array_equal(got[:2], want[:2])
        assert not np.allclose(got[2], want[2])
        ours = np.asarray(explore(dataclasses.replace(cfg, greedy_envs=0), fns.nets, one, s.obs, s.goal, key))
        np.testing.assert_array_equal(ours[2], got[2])  # the exploring env's draw is the one without greedy envs
        assert not np.allclose(ours[:2], want[:2])
    for n in (8, 9):  # one env at least explores
        with pytest.raises(ValueError, match="--greedy-envs must be below --n-envs"):
            Config(n_envs=8, greedy_envs=n).validate()
    Config(n_envs=8, greedy_envs=7).validate()
    Config(n_envs=1, greedy_envs=0).validate()


def test_fourier_inputs_match_a_numpy_oracle_and_widen_actor_and_critic(env):
    """--fourier K: every normalised observation and goal entry x also enters as sin / cos of
    2 pi 2^k x / (2 norm_clip), k < K (NumPy), ahead of the first layer of actor and critic; the
    critic's action enters as it is."""
    from gcil_jax.learner import make_model
    from gcil_jax.networks import fourier_features

    x = np.random.default_rng(2).uniform(-5, 5, size=(3, 4)).astype(np.float32)
    ang = 2 * np.pi * x[..., None] * 2.0 ** np.arange(3) / 10.0
    want = np.concatenate([x, np.sin(ang).reshape(3, -1), np.cos(ang).reshape(3, -1)], -1)
    np.testing.assert_allclose(np.asarray(fourier_features(jnp.asarray(x), 3, 10.0)), want, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(fourier_features(jnp.asarray(x), 0, 10.0)), x)

    cfg = tiny(fourier=3)
    model = make_model(cfg, env)
    o, g, a = jnp.zeros((1, env.obs_dim)), jnp.zeros((1, env.goal_dim)), jnp.zeros((1, env.act_dim))
    width = (env.obs_dim + env.goal_dim) * 7
    actor = model.actor.init(jax.random.PRNGKey(0), o, g)["params"]
    critic = model.critic.init(jax.random.PRNGKey(0), o, g, a)["params"]
    assert actor["MLP_0"]["Dense_0"]["kernel"].shape[0] == width
    assert critic["MLP_0"]["Dense_0"]["kernel"].shape[0] == width + env.act_dim
    assert model.actor.period == model.critic.period == 2 * cfg.norm_clip
