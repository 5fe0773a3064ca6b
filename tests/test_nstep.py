"""n-step returns: the buffer's consecutive steps and the return against plain-NumPy oracles,
and one training chunk with n = 3 against the same program's one-step update."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gcil_jax import buffer as rb
from gcil_jax.losses import n_step_return

from conftest import tiny
from test_buffer import AD, GD, OD, T, _episodes


def test_sample_steps_are_the_sampled_transition_and_its_successors():
    rng = np.random.default_rng(3)
    buf = rb.add(rb.init(40, T, OD, GD, AD), _episodes(25, rng))
    key, n = jax.random.PRNGKey(7), 4
    one = rb.sample(buf, key, 3000, 0.7)
    steps, valid = rb.sample_steps(buf, key, 3000, 0.7, n)
    for a, b in zip(one, jax.tree.map(lambda x: x[:, 0], steps)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    obs, valid = np.asarray(steps.obs), np.asarray(valid)
    ep, t = obs[:, 0, 0].astype(int), obs[:, 0, 1].astype(int)
    length = {int(e): int(L) for e, L in zip(np.asarray(buf.obs[:25, 0, 0]), np.asarray(buf.length[:25]))}
    L = np.array([length[e] for e in ep])
    for k in range(n):  # oracle: step k is t + k of the same episode while t + k < L, else the last one
        np.testing.assert_array_equal(valid[:, k], t + k < L)
        np.testing.assert_array_equal(obs[:, k, 0], ep)
        np.testing.assert_array_equal(obs[:, k, 1], np.minimum(t + k, L - 1))
        np.testing.assert_array_equal(np.asarray(steps.next_obs)[:, k, 1], np.minimum(t + k, L - 1) + 1)
        np.testing.assert_array_equal(np.asarray(steps.goal)[:, k], np.asarray(one.goal))
    assert valid[:, 1:].any() and not valid[:, 1:].all()


def _oracle(r, done, valid, gamma):
    """Walk the steps: add gamma^k r_k, stop after a success (no bootstrap) or before an invalid step."""
    rets, discs, lasts = [], [], []
    for rr, dd, vv in zip(r, done, valid):
        ret, m, ended = 0.0, 0, False
        for k in range(len(rr)):
            if not vv[k]:
                break
            ret += gamma ** k * rr[k]
            m = k + 1
            if dd[k]:
                ended = True
                break
        rets.append(ret), discs.append(0.0 if ended else gamma ** m), lasts.append(m - 1)
    return np.array(rets), np.array(discs), np.array(lasts)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_n_step_return_matches_a_python_walk(n):
    rng = np.random.default_rng(n)
    B, gamma = 500, 0.97
    r = rng.normal(size=(B, n)).astype(np.float32)
    done = (rng.uniform(size=(B, n)) < 0.25).astype(np.float32)
    valid = np.arange(n)[None] < rng.integers(1, n + 1, size=(B, 1))  # a prefix, at least one step
    ret, disc, last = n_step_return(jnp.asarray(r), jnp.asarray(done), jnp.asarray(valid, jnp.float32), gamma)
    o_ret, o_disc, o_last = _oracle(r, done, valid, gamma)
    np.testing.assert_allclose(np.asarray(ret), o_ret, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(disc), o_disc, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(last), o_last)
    if n > 1:
        assert (o_disc == 0).any() and (o_disc == gamma ** n).any() and (o_disc > gamma ** n).any()


def test_n_step_training_fits_the_walked_return_and_bootstraps_after_it(env, demos):
    """n = 3 on the tiny config with expert replay: the chunk runs against the one-step program
    (losses finite, different), and one update's critic batch is, row by row, the Python walk's
    return and discount over the rewards of its steps, bootstrapped from the next state of the
    last counted step, under the first step's state, action and goal."""
    from gcil_jax.train import make_train

    cfg = tiny(algo="goalgail", expert_replay=True, n_step=3).validate()
    runs = {}
    for n in (1, 3):
        fns = make_train(tiny(algo="goalgail", expert_replay=True, n_step=n).validate(), env, demos)
        runs[n] = (fns, *fns.chunk(fns.init(jnp.arange(1))))
    (_, L1, i1), (fns, L3, i3) = runs[1], runs[3]
    assert np.isfinite(np.asarray(i3["critic_loss"])).all() and np.isfinite(np.asarray(i3["actor_loss"])).all()
    assert int(L3.updates[0]) == int(L1.updates[0]) == cfg.cycles_per_chunk * cfg.updates_per_cycle
    assert not np.allclose(np.asarray(i1["critic_loss"]), np.asarray(i3["critic_loss"]))

    one = jax.tree.map(lambda x: x[0], L3)
    batch, (steps, valid), ret, disc, fit = jax.jit(fns.critic_batch)(one, jax.random.PRNGKey(4))
    B = cfg.batch_size + cfg.expert_batch_size
    assert batch.obs.shape[0] == B and steps.obs.shape[:2] == (B, 3)
    per_step = [fns.reward(one, jax.tree.map(lambda x: x[:, k], steps)) for k in range(3)]
    r = np.stack([np.asarray(p[0]) for p in per_step], 1)
    done = np.stack([np.asarray(p[1]) for p in per_step], 1)
    valid = np.asarray(valid)
    o_ret, o_disc, o_last = _oracle(r, done, valid, float(env.gamma))
    np.testing.assert_allclose(np.asarray(ret), o_ret, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(disc), o_disc, rtol=1e-5)
    nxt = np.asarray(steps.next_obs)
    np.testing.assert_array_equal(np.asarray(fit.next_obs), nxt[np.arange(B), o_last])
    for f in ("obs", "action", "goal"):
        np.testing.assert_array_equal(np.asarray(getattr(fit, f)), np.asarray(getattr(steps, f))[:, 0])
    both = valid[:, 1:]  # consecutive steps: step k + 1 starts where step k ended
    np.testing.assert_array_equal(np.asarray(steps.obs)[:, 1:][both], nxt[:, :-1][both])
    assert (o_disc == 0).any() and (o_last > 0).any()  # successes and multi-step rows both occur


def test_n_step_bc_her_without_expert_replay_traces(env, demos):
    """BC+HER with n = 3 and no expert replay: the agent batch carries its steps, the BC batch only
    the first (traced abstractly: nothing is compiled)."""
    from gcil_jax.train import make_train

    fns = make_train(tiny(algo="bc_her", expert_replay=False, n_step=3).validate(), env, demos)
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), jax.eval_shape(fns.init, jnp.arange(1)))
    batch, (steps, valid), ret, disc, fit = jax.eval_shape(fns.critic_batch, one, jax.random.PRNGKey(0))
    B = tiny().batch_size
    assert batch.obs.shape[0] == B and steps.obs.shape[:2] == valid.shape == (B, 3) and ret.shape == disc.shape == (B,)
    _, info = jax.eval_shape(fns.update_one, one, jax.random.PRNGKey(1))
    assert "bc_loss" in info and info["critic_loss"].shape == ()
