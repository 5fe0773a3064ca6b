"""Throughput of the fused chunk: compile time, updates/s and env-steps/s per seed count.

Timings are medians of repeated chunk calls after a warm-up call.  Run with
``gcil-jax bench``; figures go to stdout as a Markdown table and to a JSON file.
"""
from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import time

import jax
import jax.numpy as jnp

from gcil_jax.config import Config, make_env, with_schedule
from gcil_jax.demos import generate
from gcil_jax.train import make_train


def bench_one(cfg: Config, repeats: int = 3) -> dict:
    env = make_env(cfg)
    demos = generate(env, cfg.n_demos, seed=cfg.demo_seed) if cfg.uses_demos else None
    fns = make_train(cfg, env, demos)
    learner = fns.init(jnp.arange(cfg.seeds))
    jax.block_until_ready(learner)
    t0 = time.perf_counter()
    compiled = fns.chunk.lower(learner).compile()
    compile_s = time.perf_counter() - t0
    learner, _ = compiled(learner)  # warm-up
    jax.block_until_ready(learner)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        learner, info = compiled(learner)
        jax.block_until_ready(info)
        times.append(time.perf_counter() - t)
    dt = statistics.median(times)
    upd = cfg.cycles_per_chunk * cfg.updates_per_cycle * cfg.seeds
    steps = cfg.cycles_per_chunk * (cfg.n_envs * env.horizon if cfg.uses_env else 0) * cfg.seeds
    disc = cfg.cycles_per_chunk * cfg.disc_updates_per_cycle * cfg.seeds if cfg.uses_disc else 0
    return {"env": cfg.env, "algo": cfg.algo, "seeds": cfg.seeds, "n_envs": cfg.n_envs,
            "batch": f"{cfg.batch_size}+{cfg.expert_batch_size}" if cfg.algo == "bc_her" else str(cfg.batch_size),
            "updates_per_cycle": cfg.updates_per_cycle,
            "disc_updates_per_cycle": cfg.disc_updates_per_cycle if cfg.uses_disc else 0,
            "compile_s": round(compile_s, 2), "chunk_s": round(dt, 3),
            "updates_per_s": round(upd / dt, 1), "disc_updates_per_s": round(disc / dt, 1),
            "env_steps_per_s": round(steps / dt, 1)}


def run_bench(cfg: Config, seeds: list[int], repeats: int = 3) -> list[dict]:
    return [bench_one(dataclasses.replace(cfg, seeds=s), repeats) for s in seeds]


def markdown(rows: list[dict]) -> str:
    cols = ["algo", "seeds", "n_envs", "batch", "updates_per_cycle", "disc_updates_per_cycle", "compile_s",
            "updates_per_s", "disc_updates_per_s", "env_steps_per_s"]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(out)


def machine() -> str:
    import os

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, {jax.devices()[0].platform}"


def main(env: str, algos: list[str], seeds: list[int], schedule: str, out: str | None, repeats: int,
         cycles: int) -> list[dict]:
    rows = []
    for algo in algos:
        cfg = with_schedule(Config(env=env, algo=algo), schedule)
        cfg = dataclasses.replace(cfg, cycles_per_chunk=cycles).validate()
        rows += run_bench(cfg, seeds, repeats)
        print(markdown(rows[-len(seeds):]), flush=True)
    text = f"machine: {machine()}\nschedule: {schedule}, {cycles} cycles per timed chunk, median of {repeats}\n\n{markdown(rows)}"
    print("\n" + text)
    if out:
        with open(out, "w") as f:
            json.dump({"machine": machine(), "schedule": schedule, "rows": rows}, f, indent=2)
    return rows


# ---------------------------------------------------------------------------------------
# Environment throughput alone: one jitted horizon of N parallel envs (random actions)
# ---------------------------------------------------------------------------------------
def env_steps_one(env_name: str, physics: str, n: int, repeats: int = 3) -> dict:
    """Env steps/s of ``n`` parallel episodes of ``env_name`` on ``physics``, stepped in one
    jitted ``scan`` over the horizon (uniform random actions; resets excluded)."""
    from envs import make

    env = make(env_name) if env_name == "four_rooms" else make(env_name, physics=physics)
    s0 = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), n))

    def roll(s, key):
        def body(s, k):
            a = jax.random.uniform(k, (n, env.act_dim), minval=-1.0, maxval=1.0)
            s = jax.vmap(env.step)(s, a)
            return s, None

        return jax.lax.scan(body, s, jax.random.split(key, env.horizon))[0]

    fn = jax.jit(roll)
    t0 = time.perf_counter()
    compiled = fn.lower(s0, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(s0, jax.random.PRNGKey(1)))  # warm-up
    times = []
    for i in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(s0, jax.random.PRNGKey(2 + i)))
        times.append(time.perf_counter() - t)
    dt = statistics.median(times)
    return {"env": env_name, "physics": physics if env_name != "four_rooms" else "jnp", "n_envs": n,
            "compile_s": round(compile_s, 2), "horizon_s": round(dt, 4),
            "env_steps_per_s": round(n * env.horizon / dt, 1)}


def env_main(env_names: list[str], physics: list[str], ns: list[int], out: str | None, repeats: int) -> list[dict]:
    rows = []
    cols = ["env", "physics", "n_envs", "compile_s", "env_steps_per_s"]
    print("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols), flush=True)
    for name in env_names:
        for ph in (physics if name != "four_rooms" else ["jnp"]):
            for n in ns:
                r = env_steps_one(name, ph, n, repeats)
                rows.append(r)
                print("| " + " | ".join(str(r[c]) for c in cols) + " |", flush=True)
    if out:
        with open(out, "w") as f:
            json.dump({"machine": machine(), "rows": rows}, f, indent=2)
    return rows
