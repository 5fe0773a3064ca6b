"""Learner sanity: TD error and BC loss fall; expert relabeling helps BC reach demo states."""

import jax
import jax.numpy as jnp
import numpy as np
import optax

from conftest import tiny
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
        return critic_loss(p, L.target_actor, L.target_critic, fns.nets, L.norm, batch, reward, reward,
                           env.gamma, 0.0, 1.0)[0]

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


def test_bc_loss_falls_and_expert_relabeling_reaches_more_demo_states(env, demos):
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
    assert rates[True] > rates[False] + 0.1, rates
