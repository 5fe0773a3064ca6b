"""Our Fetch Pick & Place against gymnasium-robotics' ``FetchPickAndPlace-v4`` (an oracle for
the simulated task): ``python -m gcil_jax.experiments.fetch_vs_gym [--episodes N]``.

Rolls the same policies out for 100 steps in both simulators and prints, per policy, the
success rate (cube within 0.05 of its goal at any step), success within 50 steps, the share of
goals already met at the start, how often the cube moved (> 3 cm) or was lifted (> 2 cm), and the
closest gripper-cube distance.  Policies: our scripted expert (``envs/fetch.py``, fed gym's
first 10 observation dims, which are ours), the expert under the training exploration
(uniform random action with probability 0.3, else Gaussian noise 0.15), under the paper's
sub-optimal expert (0.4, 0.2), and uniform random actions.  Both simulate gymnasium-robotics' robot model; ``tests/test_fetch_gym_oracle.py`` checks
step by step that they are the same simulation.
"""
from __future__ import annotations

import argparse
import sys
import types

import numpy as np

POLICIES = {"expert": (0.0, 0.0, True), "explore(0.3,0.15)": (0.3, 0.15, True),
            "subopt(0.4,0.2)": (0.4, 0.2, True), "random": (0.0, 0.0, False)}


def gym_fetch_env(max_episode_steps: int = 100):
    """gymnasium-robotics' ``FetchPickAndPlace-v4``, unwrapped (its helpers patched for MuJoCo >= 4)."""
    try:
        import gymnasium as gym
        import gymnasium_robotics
        from gymnasium_robotics.utils import mujoco_utils
    except ImportError as e:
        raise SystemExit(f"fetch_vs_gym: error: needs gymnasium-robotics ({e}); pip install gymnasium-robotics")
    import mujoco

    # gymnasium-robotics 1.4 compares model.jnt_type entries with mujoco.mjtJoint members, which
    # MuJoCo >= 4 no longer equates with integers: hand its helpers integer joint types.
    ints = types.SimpleNamespace(**{n: int(getattr(mujoco.mjtJoint, n)) for n in mujoco.mjtJoint.__members__})
    shim = types.SimpleNamespace(**{k: getattr(mujoco, k) for k in dir(mujoco) if not k.startswith("__")})
    shim.mjtJoint = ints
    mujoco_utils.mujoco = shim
    gym.register_envs(gymnasium_robotics)
    return gym.make("FetchPickAndPlace-v4", max_episode_steps=max_episode_steps).unwrapped


def _stats(cube, grip, goal, first):
    """cube, grip: (n, T+1, 3); goal (n, 3); first: (n,) first success step or -1."""
    return {"success": np.mean(first >= 0), "within50": np.mean((first >= 0) & (first < 50)),
            "at_start": np.mean(np.linalg.norm(cube[:, 0] - goal, axis=-1) < 0.05),
            "moved": np.mean(np.linalg.norm(cube[:, -1] - cube[:, 0], axis=-1) > 0.03),
            "lifted": np.mean(cube[..., 2].max(1) - cube[:, 0, 2] > 0.02),
            "closest": np.linalg.norm(grip - cube, axis=-1).min(1).mean()}


def gym_rollouts(env, expert, n, eps, sigma, use_expert, rng):
    cubes, grips, goals, firsts = [], [], [], []
    for _ in range(n):
        d, _ = env.reset(seed=int(rng.integers(1 << 30)))
        o, g = d["observation"][:10], d["desired_goal"]
        traj, first = [o], -1
        for t in range(100):
            a = expert(o, g) if use_expert else np.zeros(4)
            a = a + sigma * rng.normal(size=4)
            if not use_expert or rng.uniform() < eps:
                a = rng.uniform(-1, 1, 4)
            d, *_ = env.step(np.clip(a, -1, 1))
            o = d["observation"][:10]
            traj.append(o)
            if first < 0 and np.linalg.norm(o[3:6] - g) < 0.05:
                first = t
        traj = np.asarray(traj)
        cubes.append(traj[:, 3:6]), grips.append(traj[:, :3]), goals.append(g), firsts.append(first)
    return _stats(np.asarray(cubes), np.asarray(grips), np.asarray(goals), np.asarray(firsts))


def our_rollouts(env, n, eps, sigma, use_expert, seed):
    import jax

    from gcil_jax.demos import collect_episodes, noisy_expert

    if use_expert:
        policy = noisy_expert(env, eps, sigma)
    else:
        policy = lambda o, g, k: jax.random.uniform(k, (o.shape[0], env.act_dim), minval=-1.0, maxval=1.0)
    e, succ = jax.jit(lambda k: collect_episodes(env, policy, k, n))(jax.random.PRNGKey(seed))
    obs, succ = np.asarray(e.obs), np.asarray(succ)
    first = np.where(succ, np.asarray(e.length) - 1, -1)
    return _stats(obs[..., 3:6], obs[..., :3], np.asarray(e.goal), first)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=100, help="episodes per policy and simulator (default 100)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error("--episodes must be at least 1")
    import jax
    import jax.numpy as jnp

    from gcil_jax.envs import make

    ours = make("fetch_pick_and_place")
    gym_env = gym_fetch_env()
    jexpert = jax.jit(ours.expert_action)
    expert = lambda o, g: np.asarray(jexpert(jnp.asarray(o, jnp.float32), jnp.asarray(g, jnp.float32)))
    rng = np.random.default_rng(a.seed)
    cols = ("success", "within50", "at_start", "moved", "lifted", "closest")
    print("policy              sim    " + "  ".join(f"{c:>8}" for c in cols))
    for name, (eps, sigma, use_expert) in POLICIES.items():
        for sim, st in (("ours", our_rollouts(ours, a.episodes, eps, sigma, use_expert, a.seed)),
                        ("gym", gym_rollouts(gym_env, expert, a.episodes, eps, sigma, use_expert, rng))):
            print(f"{name:<19} {sim:<5}  " + "  ".join(f"{st[c]:8.3f}" for c in cols), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
