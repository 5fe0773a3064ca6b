"""What does a trained policy do?  ``python -m gcil_jax.experiments.probe RUN_DIR``

Rolls the run's deterministic policy (``--seed-index``, default 0; ``--checkpoint``, default the
best) out on the task's evaluation goals and prints what it does.  Four Rooms: coverage per room
and door, and how the failed episodes end (at rest, pushing into a wall or flipping between two
points, and how far from the goal).  Block Pusher: how often and how far the block
moved, in which direction, how close the agent got to its own (a, b) goal.  Pick & Place: how
close the gripper came to the cube, how often the cube moved or was lifted, how close it came to
its goal (Stack Two: each cube's, and how many episodes start as successes).  All: the discriminator's mean logit on the expert's transitions against the
policy's, split by the policy's successful and failed episodes (gail / goalgail runs);
at the demos' states, the critic's value of the expert's action against the policy's and the
distance between the two actions (runs with a critic);
``--policy-from OTHER_RUN`` rolls out another run's policy (e.g. a HER run that solves the
task) to see whether this run's discriminator scores success above failure (docs/NOTEBOOK.md, the MuJoCo tasks' diagnosis).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def probe(run_dir: str, seed_index: int = 0, policy_from: str | None = None, checkpoint: str | int = "best") -> dict:
    import jax
    import jax.numpy as jnp

    from gcil_jax.demos import collect_episodes, sampled_part
    from gcil_jax.driver import load_demos, restore_run

    cfg, env, fns, learner, _ = restore_run(run_dir, checkpoint=checkpoint)
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"--seed-index must be in [0, {cfg.seeds - 1}]")
    one = jax.tree.map(lambda x: x[seed_index], learner)
    actor_fns, actor = fns, one
    if policy_from is not None:  # roll out another run's policy, scored by this run's discriminator
        cfg2, _, actor_fns, learner2, _ = restore_run(policy_from)
        if cfg2.env != cfg.env:
            raise ValueError(f"--policy-from run {policy_from!r} is {cfg2.env}, not {cfg.env}")
        actor = jax.tree.map(lambda x: x[0], learner2)
    goals = env.eval_goals()
    eps, succ = collect_episodes(env, lambda o, g, k: actor_fns.policy(actor, o, g), jax.random.PRNGKey(1),
                                 goals.shape[0], goals)
    obs, g = np.asarray(eps.obs), np.asarray(goals)
    out = {"episodes": int(obs.shape[0]), "success": float(np.mean(np.asarray(succ)))}
    if cfg.env == "four_rooms":  # coverage per room and door (the farthest room is the start's opposite)
        from gcil_jax.envs.four_rooms import REGION_NAMES, region_of

        reg, ok = region_of(g), np.asarray(succ).astype(bool)
        out.update({f"coverage {name}": float(ok[reg == r].mean()) for r, name in enumerate(REGION_NAMES)})
        out.update(failures_at_rest(obs[..., :2], np.asarray(eps.actions), g, ok))
    elif cfg.env == "block_pusher":  # obs: agent xy, block xy, block velocity
        moved = obs[:, -1, 2:4] - obs[:, 0, 2:4]
        out.update({"block_moved_share": float(np.mean(np.linalg.norm(moved, axis=-1) > 0.05)),
                    "block_mean_displacement_xy": np.round(moved.mean(0), 3).tolist(),
                    "agent_to_own_goal": float(np.linalg.norm(obs[:, -1, :2] - g[:, 2:4], axis=-1).mean()),
                    "closest_agent_block": float(np.linalg.norm(obs[:, :, :2] - obs[:, :, 2:4], axis=-1).min(1).mean())})
    else:  # obs: gripper xyz, each cube's xyz, ... (Stack Two: cube 0 stands at its goal, cube 1 is carried)
        grip = obs[..., :3]
        out["gripper_travel"] = float(np.linalg.norm(grip[:, -1] - grip[:, 0], axis=-1).mean())
        for i in range(env.n_obj):
            cube, gi = obs[..., 3 + 3 * i: 6 + 3 * i], g[:, None, 3 * i: 3 * i + 3]
            to_goal = np.linalg.norm(cube - gi, axis=-1)
            tag = "cube" if env.n_obj == 1 else f"cube{i}"
            out.update({f"closest_gripper_{tag}": float(np.linalg.norm(grip - cube, axis=-1).min(1).mean()),
                        f"{tag}_moved_share": float(np.mean(np.linalg.norm(cube[:, -1] - cube[:, 0], axis=-1) > 0.03)),
                        f"{tag}_lifted_share": float(np.mean(cube[..., 2].max(1) - cube[:, 0, 2] > 0.02)),
                        f"{tag}_to_goal_start": float(to_goal[:, 0].mean()),
                        f"{tag}_to_goal_closest": float(to_goal.min(1).mean())})
        if env.n_obj > 1:  # the success test is on the 6-D goal
            d6 = np.linalg.norm(obs[..., 3: 3 + 3 * env.n_obj] - g[:, None], axis=-1)
            out["start_successes"] = float(np.mean(d6[:, 0] < env.success_dist))
    if cfg.uses_env and cfg.uses_demos:  # does the critic rank the expert's own action above the policy's at demo states?
        out.update(critic_at_demos(fns, one))
    act = np.asarray(eps.actions)
    out["action_saturated_share"] = float(np.mean(np.abs(act) > 0.99))  # a policy pinned at its bounds
    out["action_mean"] = np.round(act.mean((0, 1)), 3).tolist()
    if cfg.uses_disc:
        def logits(o, a, goal, length):
            """Mean D logit over each episode's transitions (padding past ``length`` left out)."""
            n, t1, d = o.shape
            gg = np.repeat(goal[:, None], t1 - 1, 1).reshape(-1, goal.shape[-1])
            lg = np.asarray(fns.disc_logit(
                one, jnp.asarray(o[:, :-1].reshape(-1, d)), jnp.asarray(a.reshape(-1, a.shape[-1])),
                jnp.asarray(o[:, 1:].reshape(-1, d)), jnp.asarray(gg))).reshape(n, t1 - 1)
            valid = np.arange(t1 - 1)[None] < np.asarray(length)[:, None]
            return (lg * valid).sum(1) / np.maximum(valid.sum(1), 1)

        demos = load_demos(cfg, env, seed=cfg.seed + seed_index)  # the demos this seed learned from
        out["disc_logit_expert"] = float(logits(np.asarray(demos.obs), np.asarray(demos.actions),
                                                np.asarray(demos.goal), demos.length).mean())
        # the policy's episodes over the span D was trained on (the demos are cut the same way)
        per_ep = logits(obs, np.asarray(eps.actions), g,
                        sampled_part(eps, cfg.full_episodes, cfg.sample_window).length)
        ok = np.asarray(succ).astype(bool)
        out["disc_logit_policy"] = float(per_ep.mean())
        # a useful shaping reward scores the policy's successful episodes above its failures
        out["disc_logit_policy_success"] = float(per_ep[ok].mean()) if ok.any() else None
        out["disc_logit_policy_failure"] = float(per_ep[~ok].mean()) if (~ok).any() else None
    return out


def failures_at_rest(pos: np.ndarray, act: np.ndarray, goal: np.ndarray, reached: np.ndarray,
                     window: int = 50) -> dict:
    """How the failed episodes end: ``pos`` (N, T + 1, 2) positions, ``act`` (N, T, 2) actions,
    ``goal`` (N, 2), ``reached`` (N,).  At rest: the position spans less than 0.5 over the last
    ``window`` steps; of those, pushing: the mean action norm there is above 0.5 (into a wall, or
    flipping back and forth between two points), against standing (an action near 0)."""
    fail = ~np.asarray(reached, bool)
    if not fail.any():
        return {"failures": 0}
    tail = pos[fail, -window - 1:]
    span = np.linalg.norm(tail.max(1) - tail.min(1), axis=-1)
    rest = span < 0.5
    push = rest & (np.linalg.norm(act[fail, -window:], axis=-1).mean(1) > 0.5)
    return {"failures": int(fail.sum()), "failures_at_rest_share": float(rest.mean()),
            "failures_pushing_share": float(push.mean()),
            "failures_final_goal_distance_median": float(np.median(np.linalg.norm(pos[fail, -1] - goal[fail], axis=-1)))}


def critic_at_demos(fns, one) -> dict:
    """The critic at the demos' transitions (``TrainFns.demo_q``, the run's expert buffer)."""
    d = {k: float(v) for k, v in fns.demo_q(one).items()}
    return {"q_demo_expert_action": d["q_expert"], "q_demo_policy_action": d["q_policy"],
            "q_prefers_policy_share": d["prefers_policy"], "policy_expert_action_l2": d["action_l2"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--seed-index", type=int, default=0)
    p.add_argument("--policy-from", metavar="RUN_DIR", default=None,
                   help="roll out this other run's policy (same task), scored by RUN_DIR's discriminator")
    from gcil_jax.cli import checkpoint_flag
    from gcil_jax.driver import TrainingError

    checkpoint_flag(p)
    a = p.parse_args(argv)

    try:
        for k, v in probe(a.run_dir, a.seed_index, a.policy_from, a.checkpoint).items():
            print(f"{k}: {v}")
    except (ValueError, FileNotFoundError, TrainingError) as e:
        print(f"probe: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
