"""Demos for fetch_pick_and_place from a "direct" expert: straight lines, no hover phase (session 9 probe).

Used for the "gG direct expert" curve: `python results/fetch_pick_and_place_paper/direct_expert.py demos.npz`,
then `gcil-jax train --env fetch_pick_and_place --schedule paper --expert-replay --demos demos.npz`.
The "gG full demos" curve used `gcil_jax.demos.full_length(generate(env, 20, seed=0))` saved the same way.
"""
import sys, numpy as np, jax, jax.numpy as jnp
from envs import make
from envs.fetch import _toward
from gcil_jax import demos as D

def direct(obs, goal):
    grip, cube, finger = obs[:3], obs[3:6], obs[9]
    d = jnp.linalg.norm(cube - grip)
    held = (d < 0.015) & (finger < 0.03)
    a_goto = _toward(grip, cube + jnp.array([0, 0, 0.03]), 1.0)
    a_down = _toward(grip, cube, 1.0)
    a_close = jnp.array([0.0, 0, 0, -1.0])
    a_carry = jnp.where(finger > 0.027, a_close, _toward(grip, goal, -1.0))
    return jnp.where(held, a_carry, jnp.where(d < 0.01, a_close, jnp.where(d < 0.05, a_down, a_goto)))

env = make("fetch_pick_and_place")
pol = jax.jit(jax.vmap(lambda o, g, k: direct(o, g)))
goals = env.eval_goals()
eps, succ = D.collect_episodes(env, lambda o, g, k: pol(o, g, jax.random.split(k, o.shape[0])), jax.random.PRNGKey(7), goals.shape[0], goals)
print("direct expert success on eval goals", float(np.mean(np.asarray(succ))), "mean length", float(np.mean(np.asarray(eps.length))))
if len(sys.argv) > 1:
    eps, succ = D.collect_episodes(env, lambda o, g, k: pol(o, g, jax.random.split(k, o.shape[0])), jax.random.PRNGKey(0), 20)
    print("demo success", float(np.mean(np.asarray(succ))))
    D.save(sys.argv[1], env, eps)
