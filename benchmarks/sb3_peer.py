"""Side by side: Stable-Baselines3 DDPG + HerReplayBuffer against gcil-jax HER on Four Rooms.

    pip install -e '.[peer]'        # stable-baselines3 (and torch); not needed for the tests
    python benchmarks/sb3_peer.py --target 0.1 --budget-s 900 --out benchmarks/sb3_peer.json

Same task (SB3 runs on ``envs.gym_adapter.make("four_rooms")`` with the trainer's default
wall model, the trainer's own jitted dynamics), same networks (2 x 64 actor and critic), batch 256, Adam 1e-3, gamma 1 - 1/300,
'future' relabeling with p = 0.8 (SB3 ``n_sampled_goal=4``), Gaussian exploration noise
0.15 and the same update-to-data ratio as gcil-jax's ``fast`` preset (one update
per 24 env steps), target averaging matched per update (0.95 per 100 updates ->
tau = 1 - 0.95^(1/100)).  Differences that stay: SB3 has no random-action epsilon (gcil-jax
explores with 0.3) and no observation normaliser.

Reports, for both, in one run: updates/s of the learner alone, env steps/s of training,
and the wall-clock time until the deterministic policy's coverage of the Four Rooms
evaluation goals first reaches ``--target`` (evaluated every ``--eval-every`` env steps;
gcil-jax evaluates once per 60k-step iteration).  Each side stops at the target or at
``--budget-s`` seconds of training.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def coverage_of(predict, task) -> float:
    """Share of ``task.eval_goals()`` the deterministic ``predict(obs_dict) -> actions``
    reaches within the horizon, all goals stepped as one batch."""
    goals = task.eval_goals()
    n = goals.shape[0]
    state = jax.vmap(task.reset_to)(jax.random.split(jax.random.PRNGKey(7), n), goals)
    step = jax.jit(jax.vmap(task.step))
    reached = np.asarray(state.success)
    for _ in range(task.horizon):
        o = np.asarray(state.obs, np.float32)
        obs = {"observation": o, "achieved_goal": np.asarray(jax.vmap(task.achieved_goal)(state.obs), np.float32),
               "desired_goal": np.asarray(goals, np.float32)}
        state = step(state, jnp.asarray(predict(obs), jnp.float32))
        reached = reached | np.asarray(state.success)
    return float(reached.mean())


def run_sb3(target: float, budget_s: float, eval_every: int, seed: int) -> dict:
    import torch
    from stable_baselines3 import DDPG, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from gcil_jax.envs.gym_adapter import make
    from gcil_jax.config import Config

    torch.set_num_threads(1)
    env = make("four_rooms", walls=Config().walls)  # the wall model gcil-jax trains on
    task = env.task
    T = task.horizon
    model = DDPG("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                 replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                 learning_rate=1e-3, buffer_size=1_000_000, batch_size=256, tau=1 - 0.95 ** (1 / 100),
                 gamma=1 - 1 / T, train_freq=(24, "step"), gradient_steps=1, learning_starts=T,
                 action_noise=NormalActionNoise(np.zeros(2), 0.15 * np.ones(2)),
                 policy_kwargs=dict(net_arch=[64, 64]), device="cpu", seed=seed, verbose=0)
    curve = []

    class Eval(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0 = time.perf_counter()
            self.eval_s = 0.0

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return True
            t = time.perf_counter()
            cov = coverage_of(lambda o: self.model.predict(o, deterministic=True)[0], task)
            self.eval_s += time.perf_counter() - t
            train_s = time.perf_counter() - self.t0 - self.eval_s
            curve.append({"env_steps": self.num_timesteps, "updates": self.model._n_updates,
                          "train_s": round(train_s, 1), "coverage": round(cov, 4)})
            print(f"  sb3: {self.num_timesteps:,} env steps, {self.model._n_updates:,} updates, "
                  f"{train_s:.0f} s, coverage {cov:.3f}", flush=True)
            return cov < target and train_s < budget_s

    cb = Eval()
    model.learn(total_timesteps=10**9, callback=cb)
    # learner alone: gradient steps from the filled buffer
    t = time.perf_counter()
    model.train(gradient_steps=500, batch_size=256)
    upd_s = 500 / (time.perf_counter() - t)
    last = curve[-1]
    hit = next((c for c in curve if c["coverage"] >= target), None)
    return {"name": "stable-baselines3 DDPG + HerReplayBuffer", "updates_per_s_learner": round(upd_s, 1),
            "env_steps_per_s_training": round(last["env_steps"] / last["train_s"], 1),
            "time_to_target_s": hit["train_s"] if hit else None,
            "env_steps_to_target": hit["env_steps"] if hit else None, "curve": curve}


def run_gcil(target: float, budget_s: float, seed: int) -> dict:
    from gcil_jax.bench import bench_one
    from gcil_jax.recipes import resolve
    from gcil_jax.driver import run

    cfg = resolve("four_rooms", "fast", ({"algo": "her", "seed": seed, "total_steps": 20_000_000},))
    b = bench_one(dataclasses.replace(cfg, cycles_per_chunk=5), repeats=3, flops=False)
    curve = []

    def stop_when(row):
        curve.append({"env_steps": row["env_steps"], "updates": row["updates"],
                      "train_s": round(row["wall_time"], 1), "coverage": round(row["coverage"], 4)})
        print(f"  gcil-jax: {row['env_steps']:,} env steps, {row['updates']:,} updates, "
              f"{row['wall_time']:.0f} s, coverage {row['coverage']:.3f}", flush=True)
        return row["coverage"] >= target or row["wall_time"] >= budget_s

    with tempfile.TemporaryDirectory() as d:
        run(cfg, d, progress=False, plot=False, log=lambda s: None, stop_when=stop_when)
    last = curve[-1]
    hit = next((c for c in curve if c["coverage"] >= target), None)
    return {"name": "gcil-jax HER (fast preset)", "updates_per_s_learner": b["updates_per_s"],
            "env_steps_per_s_training": round(last["env_steps"] / last["train_s"], 1),
            "compile_s": b["compile_s"], "time_to_target_s": hit["train_s"] if hit else None,
            "env_steps_to_target": hit["env_steps"] if hit else None, "curve": curve}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--target", type=float, default=0.1, help="coverage level to time (default 0.1)")
    p.add_argument("--budget-s", type=float, default=900, help="training seconds per side at most (default 900)")
    p.add_argument("--eval-every", type=int, default=60_000, help="SB3 evaluation period in env steps (default 60000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON file for the results")
    a = p.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("needs stable-baselines3: pip install -e '.[peer]'", file=sys.stderr)
        return 2
    from gcil_jax.bench import machine

    print("gcil-jax HER ...", flush=True)
    ours = run_gcil(a.target, a.budget_s, a.seed)
    print("stable-baselines3 DDPG + HER ...", flush=True)
    peer = run_sb3(a.target, a.budget_s, a.eval_every, a.seed)
    res = {"machine": machine(), "target": a.target, "budget_s": a.budget_s, "runs": [ours, peer]}
    cols = ["name", "updates_per_s_learner", "env_steps_per_s_training", "time_to_target_s", "env_steps_to_target"]
    print("\n| " + " | ".join(cols) + " |\n|" + "---|" * len(cols))
    for r in res["runs"]:
        print("| " + " | ".join(str(r.get(c)) for c in cols) + " |")
    if a.out:
        with open(a.out, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
