"""What does a trained MuJoCo-task policy do?  ``python -m experiments.probe RUN_DIR``

Rolls the run's deterministic policy (``--seed-index``, default 0) out on the task's evaluation
goals and prints what it does with the object.  Block Pusher: how often and how far the block
moved, in which direction, how close the agent got to its own (a, b) goal.  Pick & Place: how
close the gripper came to the cube, how often the cube moved or was lifted, how close it came to
its goal.  Both: the discriminator's mean logit on the expert's transitions against the
policy's (gail / goalgail runs).  Used for issue 4's diagnosis (README, "MuJoCo tasks").
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def probe(run_dir: str, seed_index: int = 0) -> dict:
    import jax
    import jax.numpy as jnp

    from gcil_jax.demos import collect_episodes
    from gcil_jax.driver import load_demos, restore_run

    cfg, env, fns, learner, _ = restore_run(run_dir)
    if cfg.env not in ("block_pusher", "fetch_pick_and_place"):
        raise ValueError(f"run {run_dir!r} is {cfg.env}; the probe reads block_pusher and fetch_pick_and_place runs")
    one = jax.tree.map(lambda x: x[seed_index], learner)
    goals = env.eval_goals()
    eps, succ = collect_episodes(env, lambda o, g, k: fns.policy(one, o, g), jax.random.PRNGKey(1), goals.shape[0], goals)
    obs, g = np.asarray(eps.obs), np.asarray(goals)
    out = {"episodes": int(obs.shape[0]), "success": float(np.mean(np.asarray(succ)))}
    if cfg.env == "block_pusher":  # obs: agent xy, block xy, block velocity
        moved = obs[:, -1, 2:4] - obs[:, 0, 2:4]
        out.update({"block_moved_share": float(np.mean(np.linalg.norm(moved, axis=-1) > 0.05)),
                    "block_mean_displacement_xy": np.round(moved.mean(0), 3).tolist(),
                    "agent_to_own_goal": float(np.linalg.norm(obs[:, -1, :2] - g[:, 2:4], axis=-1).mean()),
                    "closest_agent_block": float(np.linalg.norm(obs[:, :, :2] - obs[:, :, 2:4], axis=-1).min(1).mean())})
    else:  # obs: gripper xyz, cube xyz, cube - gripper, finger opening
        grip, cube = obs[..., :3], obs[..., 3:6]
        to_goal = np.linalg.norm(cube - g[:, None], axis=-1)
        out.update({"closest_gripper_cube": float(np.linalg.norm(grip - cube, axis=-1).min(1).mean()),
                    "cube_moved_share": float(np.mean(np.linalg.norm(cube[:, -1] - cube[:, 0], axis=-1) > 0.03)),
                    "cube_lifted_share": float(np.mean(cube[..., 2].max(1) - cube[:, 0, 2] > 0.02)),
                    "cube_to_goal_start": float(to_goal[:, 0].mean()),
                    "cube_to_goal_closest": float(to_goal.min(1).mean())})
    if cfg.uses_disc:
        def logits(o, a, goal):
            n, t1, d = o.shape
            gg = np.repeat(goal[:, None], t1 - 1, 1).reshape(-1, goal.shape[-1])
            return float(np.mean(np.asarray(fns.disc_logit(
                one, jnp.asarray(o[:, :-1].reshape(-1, d)), jnp.asarray(a.reshape(-1, a.shape[-1])),
                jnp.asarray(o[:, 1:].reshape(-1, d)), jnp.asarray(gg)))))

        demos = load_demos(cfg, env)
        do = np.asarray(demos.obs)
        out["disc_logit_expert"] = logits(do, np.asarray(demos.actions), np.asarray(demos.goal))
        out["disc_logit_policy"] = logits(obs, np.asarray(eps.actions), g)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--seed-index", type=int, default=0)
    a = p.parse_args(argv)
    from gcil_jax.driver import TrainingError

    try:
        for k, v in probe(a.run_dir, a.seed_index).items():
            print(f"{k}: {v}")
    except (ValueError, FileNotFoundError, TrainingError) as e:
        print(f"probe: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
