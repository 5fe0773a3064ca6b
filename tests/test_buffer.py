"""Hindsight and expert relabeling against a plain-NumPy oracle."""
import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax import buffer as rb

T, OD, GD, AD = 12, 3, 2, 2


def _episodes(n, rng, base=0):
    """Episodes whose states encode (episode id, time) so a sample can be traced back."""
    t = np.arange(T + 1, dtype=np.float32)
    ep_ids = base + np.arange(n, dtype=np.float32)
    obs = np.stack([np.broadcast_to(ep_ids[:, None], (n, T + 1)), np.broadcast_to(t, (n, T + 1)),
                    rng.normal(size=(n, T + 1)).astype(np.float32)], -1)
    ag = obs[..., :2] + 0.0
    actions = rng.uniform(-1, 1, size=(n, T, AD)).astype(np.float32)
    goal = np.stack([ep_ids, np.full(n, 100.0, np.float32)], -1)  # never achieved
    length = rng.integers(1, T + 1, size=n).astype(np.int32)
    return rb.Episodes(*(jnp.asarray(x) for x in (obs, ag, actions, goal, length)))


def _oracle_check(buf_np, tr, p):
    """NumPy oracle: every sampled row is a stored transition, its next state is t + 1 of
    the same episode, and a relabeled goal is an achieved goal of the same episode at an
    index in [t + 1, L]."""
    obs, ag, length, goal = buf_np
    ep = np.asarray(tr.obs[:, 0]).astype(int)
    t = np.asarray(tr.obs[:, 1]).astype(int)
    slot = {int(e): i for i, e in enumerate(obs[:, 0, 0])}
    idx = np.array([slot[e] for e in ep])
    L = length[idx]
    assert (t >= 0).all() and (t < L).all()
    np.testing.assert_array_equal(np.asarray(tr.next_obs[:, 1]), t + 1)
    np.testing.assert_array_equal(np.asarray(tr.next_obs[:, 0]), ep)
    np.testing.assert_allclose(np.asarray(tr.obs), obs[idx, t])
    rel = np.asarray(tr.relabeled)
    g = np.asarray(tr.goal)
    # relabeled: same episode, index in [t+1, L]
    assert (g[rel, 0] == ep[rel]).all()
    fut = g[rel, 1].astype(int)
    assert (fut >= t[rel] + 1).all() and (fut <= L[rel]).all()
    # not relabeled: the episode's own goal
    np.testing.assert_allclose(g[~rel], goal[idx[~rel]])
    return idx, t, L, fut, rel


def test_future_relabel_matches_numpy_oracle():
    rng = np.random.default_rng(0)
    eps = _episodes(30, rng)
    buf = rb.add(rb.init(64, T, OD, GD, AD), eps)
    tr = jax.jit(rb.sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 20000, 0.8)
    npb = (np.asarray(buf.obs[:30]), np.asarray(buf.ag[:30]), np.asarray(buf.length[:30]), np.asarray(buf.goal[:30]))
    idx, t, L, fut, rel = _oracle_check(npb, tr, 0.8)
    # relabel fraction is 0.8
    assert abs(rel.mean() - 0.8) < 0.015
    # transitions are uniform over all stored transitions: episode frequency ~ its length
    freq = np.bincount(idx, minlength=30) / len(idx)
    np.testing.assert_allclose(freq, npb[2] / npb[2].sum(), atol=0.01)
    # future offsets are uniform on {1, ..., L - t}: normalised position has mean 1/2
    span = (L - t)[rel]
    u = (fut - t[rel] - 0.5) / span  # uniform on (0, 1) under the oracle
    assert abs(u.mean() - 0.5) < 0.01
    # every offset value is hit for the longest spans (no off-by-one at either end)
    longest = span == span.max()
    assert set(fut[longest] - t[rel][longest]) == set(range(1, span.max() + 1))


def test_relabel_probability_zero_and_one():
    rng = np.random.default_rng(1)
    buf = rb.add(rb.init(16, T, OD, GD, AD), _episodes(10, rng))
    t0 = rb.sample(buf, jax.random.PRNGKey(1), 2000, 0.0)
    t1 = rb.sample(buf, jax.random.PRNGKey(1), 2000, 1.0)
    assert not bool(t0.relabeled.any()) and bool(t1.relabeled.all())
    assert (np.asarray(t0.goal[:, 1]) == 100.0).all()


def test_ring_buffer_overwrites_oldest_and_samples_only_filled():
    rng = np.random.default_rng(2)
    buf = rb.init(8, T, OD, GD, AD)
    add = jax.jit(rb.add)
    for k in range(5):  # 15 episodes into 8 slots, 3 at a time
        buf = add(buf, _episodes(3, rng, base=3 * k))
    assert int(buf.size) == 8 and int(buf.ptr) == 15 % 8
    stored = sorted(np.asarray(buf.obs[:, 0, 0]).astype(int).tolist())
    assert stored == list(range(7, 15))
    tr = rb.sample(buf, jax.random.PRNGKey(0), 4000, 0.5)
    assert set(np.asarray(tr.obs[:, 0]).astype(int)) <= set(stored)
    # a partly filled buffer never samples empty slots
    part = rb.add(rb.init(8, T, OD, GD, AD), _episodes(2, rng, base=50))
    tr = rb.sample(part, jax.random.PRNGKey(0), 4000, 0.5)
    assert set(np.asarray(tr.obs[:, 0]).astype(int)) == {50, 51}


def test_rewards_recomputed_for_the_relabeled_goal(env):
    """Reward at sampling time = success test of next achieved goal vs the (relabeled) goal."""
    from gcil_jax.demos import collect_episodes, noisy_expert

    eps, _ = collect_episodes(env, noisy_expert(env, 0.3, 0.3), jax.random.PRNGKey(0), 16)
    buf = rb.add(rb.init(16, env.horizon, 2, 2, 2), eps)
    tr = rb.sample(buf, jax.random.PRNGKey(5), 5000, 0.8)
    r = np.asarray(env.is_success(tr.next_ag, tr.goal))
    oracle = np.linalg.norm(np.asarray(tr.next_ag) - np.asarray(tr.goal), axis=-1) < 1.0
    np.testing.assert_array_equal(r, oracle)
    # relabeled goals are often reached (offset 1 is always within 1.0), original ones rarely
    rel = np.asarray(tr.relabeled)
    assert r[rel].mean() > 0.2 > r[~rel].mean()
    # changing the goal changes the reward
    far = rb.Transition(*tr[:5], goal=tr.goal + 50.0, relabeled=tr.relabeled)
    assert not np.asarray(env.is_success(far.next_ag, far.goal)).any()


def test_expert_relabeling_uses_later_states_of_the_same_demo(demos):
    buf = rb.from_episodes(demos)
    tr = rb.sample(buf, jax.random.PRNGKey(0), 5000, 1.0)
    ep, t, fut, rel = rb.draw_indices(buf, jax.random.PRNGKey(0), 5000, 1.0)
    ep, t, fut = np.asarray(ep), np.asarray(t), np.asarray(fut)
    L = np.asarray(demos.length)[ep]
    assert (fut > t).all() and (fut <= L).all()
    np.testing.assert_allclose(np.asarray(tr.goal), np.asarray(demos.ag)[ep, fut])
    np.testing.assert_allclose(np.asarray(tr.action), np.asarray(demos.actions)[ep, t])
