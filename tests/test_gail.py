"""goalGAIL: the discriminator, its gradient penalty, input variants, rewards, state-only
demos and the sub-optimal expert."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from conftest import tiny
from gcil_jax import buffer as rb
from gcil_jax import demos as dm
from gcil_jax.driver import run
from gcil_jax.losses import disc_loss, gradient_penalty
from gcil_jax.networks import Discriminator, disc_features
from gcil_jax.train import make_train


def _disc(dim, key=0):
    mod = Discriminator(hidden=(32, 32))
    params = mod.init(jax.random.PRNGKey(key), jnp.zeros((1, dim)))["params"]
    return params, lambda p, x: mod.apply({"params": p}, x)


def test_discriminator_separates_expert_from_agent():
    rng = np.random.default_rng(0)
    expert = jnp.asarray(rng.normal(0.7, 0.5, size=(256, 6)), jnp.float32)
    agent = jnp.asarray(rng.normal(-0.7, 0.5, size=(256, 6)), jnp.float32)
    params, apply = _disc(6)
    tx = optax.adam(1e-3)
    opt = tx.init(params)

    @jax.jit
    def step(p, o, k):
        (_, info), g = jax.value_and_grad(disc_loss, has_aux=True)(p, apply, agent, expert, k, 10.0)
        u, o = tx.update(g, o, p)
        return optax.apply_updates(p, u), o, info

    for i in range(200):
        params, opt, info = step(params, opt, jax.random.PRNGKey(i))
    assert float(info["disc_expert_acc"]) > 0.95 and float(info["disc_agent_acc"]) > 0.95
    # expert = real: D is high on expert data
    assert float(jnp.mean(apply(params, expert))) > 0 > float(jnp.mean(apply(params, agent)))


def test_gradient_penalty_matches_finite_differences():
    params, apply = _disc(5, key=3)
    rng = np.random.default_rng(1)
    agent = jnp.asarray(rng.normal(size=(8, 5)), jnp.float32)
    expert = jnp.asarray(rng.normal(size=(8, 5)), jnp.float32)
    key = jax.random.PRNGKey(4)
    gp = float(gradient_penalty(params, apply, agent, expert, key))
    u = np.asarray(jax.random.uniform(key, (8, 1)))
    x_hat = (u * np.asarray(expert) + (1 - u) * np.asarray(agent)).astype(np.float64)
    f = lambda x: np.asarray(apply(params, jnp.asarray(x, jnp.float32)), np.float64)
    h = 1e-2
    grads = np.zeros_like(x_hat)
    for j in range(5):
        e = np.zeros(5)
        e[j] = h
        grads[:, j] = (f(x_hat + e) - f(x_hat - e)) / (2 * h)
    oracle = np.mean((np.linalg.norm(grads, axis=-1) - 1.0) ** 2)
    assert gp == pytest.approx(oracle, rel=2e-3, abs=1e-5)
    # switchable: gp_weight 0 leaves only the cross-entropy
    l0, i0 = disc_loss(params, apply, agent, expert, key, 0.0)
    l1, _ = disc_loss(params, apply, agent, expert, key, 10.0)
    assert float(l0) == pytest.approx(float(i0["disc_loss"]))
    assert float(l1) == pytest.approx(float(l0) + 10 * gp, rel=1e-4)


@pytest.mark.parametrize("kind, reads", [("sg", {"obs", "goal"}), ("ssg", {"obs", "next_obs", "goal"}),
                                         ("sag", {"obs", "action", "goal"})])
def test_each_input_variant_reads_exactly_its_fields(kind, reads):
    rng = np.random.default_rng(2)
    args = {k: jnp.asarray(rng.normal(size=(4, 2)), jnp.float32) for k in ("obs", "action", "next_obs", "goal")}
    x = disc_features(kind, **args)
    assert x.shape == (4, 2 * len(reads))
    params, apply = _disc(x.shape[-1])
    for name in args:
        g = jax.grad(lambda v: apply(params, disc_features(kind, **{**args, name: v})).sum())(args[name])
        assert bool(jnp.any(g != 0)) == (name in reads), (kind, name)


def _state_only_file(tmp_path, env, demos, garbage_actions=None):
    path = str(tmp_path / ("so.npz" if garbage_actions is None else "ga.npz"))
    eps = demos if garbage_actions is None else demos._replace(actions=jnp.full_like(demos.actions, garbage_actions))
    dm.save(path, env, eps, include_actions=garbage_actions is not None)
    return path


def test_reward_uses_the_relabeled_goal(env, demos):
    for algo in ("her", "goalgail"):
        cfg = tiny(algo=algo, reward_mix="paper")
        fns = make_train(cfg, env, demos)
        L = fns.init(jnp.arange(1))
        L, _ = fns.chunk(L)
        one = jax.tree.map(lambda x: x[0], L)
        batch = rb.sample(one.buffer, jax.random.PRNGKey(0), 256, 1.0)
        r, done = fns.reward(one, batch)
        far = batch._replace(goal=batch.goal + jnp.array([-10.0, -10.0]))
        r2, done2 = fns.reward(one, far)
        assert float(done.mean()) > 0.2 and float(done2.mean()) == 0.0
        assert not np.allclose(np.asarray(r), np.asarray(r2))
        if algo == "goalgail":  # the discriminator term changes with the goal too
            nd = np.asarray(done) == 0
            assert not np.allclose(np.asarray(r)[nd], np.asarray(r2)[nd])
            assert float(r2.max()) <= 0.0  # log D <= 0 and no success
            # --train-success exact: only goal == next achieved goal succeeds (the paper's indicator)
            fns_ex = make_train(dataclasses.replace(cfg, train_success="exact"), env, demos)
            near = batch._replace(goal=batch.next_ag + 0.5)  # within 1.0: a threshold success
            exact = batch._replace(goal=batch.next_ag)
            assert float(fns.reward(one, near)[1].min()) == 1.0
            assert float(fns_ex.reward(one, near)[1].max()) == 0.0
            assert float(fns_ex.reward(one, exact)[1].min()) == 1.0


def _np_disc_logit(params, x):
    """D(x) in plain NumPy from the flax parameters: tanh hidden layers, linear output."""
    layers = params["MLP_0"]
    names = sorted(layers, key=lambda n: int(n.split("_")[1]))
    h = np.asarray(x, np.float64)
    for i, n in enumerate(names):
        h = h @ np.asarray(layers[n]["kernel"], np.float64) + np.asarray(layers[n]["bias"], np.float64)
        if i < len(names) - 1:
            h = np.tanh(h)
    return h[..., 0]


@pytest.mark.parametrize("mix, w_task", [("paper", 0.7), ("original", 0.0), ("capped", 1.0)])
def test_reward_against_a_numpy_oracle(env, demos, mix, w_task):
    """r = w_task * 1[goal == next achieved goal] + delta * log(sigmoid(D(s, s', g)) + 1e-8),
    on demo transitions with a freshly initialised D (no chunk to compile)."""
    cfg = tiny(algo="goalgail", reward_mix=mix, delta=0.3, disc_input="ssg", train_success="exact")
    fns = make_train(cfg, env, demos)
    one = jax.tree.map(lambda x: x[0], fns.init(jnp.arange(1)))
    batch = rb.sample(one.expert, jax.random.PRNGKey(3), 128, 0.0)
    hit = np.arange(128) % 2 == 0  # half the goals set to the next achieved goal: exact successes
    batch = batch._replace(goal=jnp.where(hit[:, None], batch.next_ag, batch.goal + 3.0))
    x = np.concatenate([np.asarray(batch.obs), np.asarray(batch.next_obs), np.asarray(batch.goal)], -1)
    log_d = np.log(1.0 / (1.0 + np.exp(-_np_disc_logit(one.disc, x))) + 1e-8)
    r, done = fns.reward(one, batch)
    np.testing.assert_array_equal(np.asarray(done), hit.astype(np.float32))
    np.testing.assert_allclose(np.asarray(r), w_task * hit + 0.3 * log_d, rtol=1e-4, atol=1e-5)


def test_state_only_demos_train_goalgail_and_ignore_actions(tmp_path, env, demos):
    so = _state_only_file(tmp_path, env, demos)
    ga = _state_only_file(tmp_path, env, demos, garbage_actions=1e6)
    quiet = dict(progress=False, plot=False, log=lambda s: None)
    cfg = tiny(algo="goalgail", disc_input="ssg", disc_updates_per_cycle=2, demos=so,
               total_steps=2 * 2 * 2 * 300)
    a = run(cfg, str(tmp_path / "a"), **quiet)
    assert a.status == "done" and np.isfinite(a.rows[-1]["disc_loss"])
    # the same run with absurd expert actions in the file is bit-identical: no action is read
    b = run(tiny(algo="goalgail", disc_input="ssg", disc_updates_per_cycle=2, demos=ga,
                 total_steps=2 * 2 * 2 * 300), str(tmp_path / "b"), **quiet)
    for x, y in zip(jax.tree.leaves((a.learner.actor, a.learner.disc, a.learner.critic)),
                    jax.tree.leaves((b.learner.actor, b.learner.disc, b.learner.critic))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    for algo, kind, er in (("bc", "ssg", False), ("bc_her", "ssg", False), ("goalgail", "sag", False),
                           ("goalgail", "ssg", True)):  # --expert-replay puts expert (s, a) into Q's batch
        with pytest.raises(dm.DemoFileError, match="needs expert actions"):
            run(tiny(algo=algo, disc_input=kind, demos=so, expert_replay=er), str(tmp_path / "c"), **quiet)


def test_noisy_expert_matches_eps_and_sigma(env):
    rng = np.random.default_rng(0)
    n = 20000
    obs = jnp.asarray(rng.uniform(-5, 3, size=(n, 2)).astype(np.float32))
    obs = obs.at[:, 0].set(jnp.clip(obs[:, 0], -7, 3)).at[:, 1].set(jnp.clip(obs[:, 1], -7, 3))  # top-right room
    goal = obs + jnp.asarray(rng.uniform(-0.04, 0.04, size=(n, 2)).astype(np.float32))  # small expert actions
    clean = np.asarray(jax.vmap(env.expert_action)(obs, goal))
    # eps: share of rows that are not the expert's action (sigma 0)
    a = np.asarray(dm.noisy_expert(env, eps=0.4, sigma=0.0)(obs, goal, jax.random.PRNGKey(1)))
    rand_rows = np.any(np.abs(a - clean) > 1e-6, axis=1)
    assert abs(rand_rows.mean() - 0.4) < 0.015
    assert np.abs(a[rand_rows]).max() <= 1.0 and abs(a[rand_rows].std() - 1 / np.sqrt(3)) < 0.02
    # sigma: the noise added to the expert's action has that standard deviation
    a = np.asarray(dm.noisy_expert(env, eps=0.0, sigma=0.3)(obs, goal, jax.random.PRNGKey(2)))
    resid = a - clean
    assert abs(resid.std() - 0.3) < 0.01 and abs(resid.mean()) < 0.01


@pytest.mark.parametrize("algo,disc_relabel_p,want", [("goalgail", None, 0.8), ("goalgail", 0.0, 0.0),
                                                      ("gail", None, 0.0), ("goalgail", 0.3, 0.3)])
def test_discriminator_agent_samples_use_disc_relabel_p(env, demos, monkeypatch, algo, disc_relabel_p, want):
    """D's agent batch is drawn with the policy's hindsight probability unless --disc-relabel-p
    says otherwise (the authors' code: 0).  Traced abstractly: nothing is compiled."""
    seen = []
    real = rb.sample

    def spy(buf, key, n, p, *a, **k):
        seen.append((n, p))
        return real(buf, key, n, p, *a, **k)

    monkeypatch.setattr(rb, "sample", spy)
    cfg = tiny(algo=algo, relabel_p=0.8, disc_relabel_p=disc_relabel_p, disc_batch_size=24).validate()
    fns = make_train(cfg, env, demos)
    learner = jax.eval_shape(fns.init, jnp.arange(1))
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), learner)
    seen.clear()
    jax.eval_shape(fns.disc_update_one, one, jax.random.PRNGKey(1))
    agent_draws = [p for n, p in seen if n == 24][:1]  # the agent batch is drawn first
    assert agent_draws == [pytest.approx(want)]


@pytest.mark.parametrize("algo,expert_replay,want", [("goalgail", True, (48, 48, None)), ("goalgail", False, (32, 32, None)),
                                                   ("bc_her", True, (48, 48, 16)), ("bc_her", False, (32, 32, 16)),
                                                   ("her", True, (32, 32, None))])
def test_expert_replay_puts_expert_rows_into_the_q_batch(env, demos, monkeypatch, algo, expert_replay, want):
    """--expert-replay: the critic and the actor's Q term see batch + expert rows (Algorithm 1);
    the BC term still sees only the expert rows; HER has no demos, so nothing changes.
    Traced abstractly: nothing is compiled."""
    import gcil_jax.updates as tr

    seen = {}
    real_c, real_a = tr.critic_loss, tr.actor_loss

    def critic_spy(params, ta, tc, nets, norm, batch, *a):
        seen["critic"] = batch.obs.shape[0]
        return real_c(params, ta, tc, nets, norm, batch, *a)

    def actor_spy(params, critic, nets, norm, batch, expert, *a, **k):
        seen["actor"], seen["bc"] = batch.obs.shape[0], None if expert is None else expert.obs.shape[0]
        return real_a(params, critic, nets, norm, batch, expert, *a, **k)

    monkeypatch.setattr(tr, "critic_loss", critic_spy)
    monkeypatch.setattr(tr, "actor_loss", actor_spy)
    cfg = tiny(algo=algo, expert_replay=expert_replay, batch_size=32, expert_batch_size=16).validate()
    fns = make_train(cfg, env, demos if cfg.uses_demos else None)
    learner = jax.eval_shape(fns.init, jnp.arange(1))
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), learner)
    jax.eval_shape(fns.update_one, one, jax.random.PRNGKey(1))
    assert (seen["critic"], seen["actor"], seen["bc"]) == want


def test_capped_reward_mix_gives_successes_target_zero(env, demos):
    """--reward-mix capped (the authors' Fetch code): r = 1[success] + delta log D, targets
    capped at 0, so a success's target is 0 whatever D says; elsewhere it is the original
    mix's target (both rewards are delta log D there)."""
    cfg = tiny(algo="goalgail", reward_mix="original")
    fns = make_train(cfg, env, demos)
    L, _ = fns.chunk(fns.init(jnp.arange(1)))
    one = jax.tree.map(lambda x: x[0], L)
    batch = rb.sample(one.buffer, jax.random.PRNGKey(0), 256, 1.0)
    capped = make_train(dataclasses.replace(cfg, reward_mix="capped"), env, demos)
    r_o, done = fns.reward(one, batch)
    r_c, done_c = capped.reward(one, batch)
    np.testing.assert_array_equal(np.asarray(done), np.asarray(done_c))
    np.testing.assert_allclose(np.asarray(r_c), np.asarray(r_o) + np.asarray(done), atol=1e-6)
    y_o, y_c = np.asarray(fns.target(one, batch)), np.asarray(capped.target(one, batch))
    succ = np.asarray(done) == 1
    assert 0.2 < succ.mean() < 1.0
    assert (y_c[succ] == 0.0).all() and (y_o[succ] < 0.0).all()  # original: delta log D < 0
    np.testing.assert_allclose(y_c[~succ], y_o[~succ], atol=1e-6)
    # --delta-anneal (Algorithm 1): after 9 rollouts at a factor 0.5 per 4, the paper mix's delta is
    # 0.3 x 0.5^2 on both terms, r = (1 - d) 1[success] + d log D (0.3 x 0.5 when annealing starts
    # after 4 rollouts, 0.3 when after 10); at factor 1 it is the recipe's 0.3
    log_d = np.asarray(r_o) / cfg.delta
    for anneal, start, d in ((0.5, 0, cfg.delta * 0.25), (0.5, 4, cfg.delta * 0.5), (0.5, 10, cfg.delta),
                             (1.0, 0, cfg.delta)):
        paper = make_train(dataclasses.replace(cfg, reward_mix="paper", delta_anneal=anneal, delta_anneal_every=4,
                                               delta_anneal_from=start), env, demos)
        r_p, _ = paper.reward(one.replace(rollouts=jnp.int32(9)), batch)
        np.testing.assert_allclose(np.asarray(r_p), (1 - d) * np.asarray(done) + d * log_d, rtol=1e-5, atol=1e-6)


def test_stored_success_flags_are_the_authors():
    """--train-success stored (the authors' GAIL): the task's test on the episode's own goal,
    gym's 50-step time-limit flag on Pick & Place, nothing on Stack Two, never for a relabeled goal."""
    from gcil_jax import envs as envs_
    from gcil_jax.rewards import stored_success

    n, t = 6, jnp.array([0, 48, 49, 49, 10, 99])
    relabeled = jnp.array([False, False, False, True, False, False])

    def batch(env, next_ag, goal):
        z = jnp.zeros((n, env.obs_dim))
        return rb.Transition(obs=z, action=jnp.zeros((n, env.act_dim)), next_obs=z, ag=next_ag, next_ag=next_ag,
                              goal=goal, relabeled=relabeled, t=t)

    pnp = envs_.make("fetch_pick_and_place", physics="mujoco")
    g = jnp.zeros((n, 3))
    at_goal = stored_success(pnp, batch(pnp, g, g))  # every cube at its goal: only the 50th step counts
    assert at_goal.tolist() == [False, False, True, False, False, False]
    stack = envs_.make("fetch_stack_two", physics="mujoco")
    assert not stored_success(stack, batch(stack, jnp.zeros((n, 6)), jnp.zeros((n, 6)))).any()
    fr = envs_.make("four_rooms")
    near = jnp.zeros((n, 2)).at[4].set(5.0)  # one far from its goal
    assert stored_success(fr, batch(fr, near, jnp.zeros((n, 2)))).tolist() == [True, True, True, False, False, True]
