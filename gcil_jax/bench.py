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

from gcil_jax.config import Config, make_env
from gcil_jax.recipes import resolve
from gcil_jax.demos import generate
from gcil_jax.sharding import padded_seeds, seed_devices
from gcil_jax.train import make_train


def _flops(fn, *args) -> float:
    """XLA's cost-analysis FLOP count of ``fn(*args)`` compiled alone (no loops inside, so
    nothing is undercounted: XLA counts a loop body once, whatever its trip count)."""
    ca = jax.jit(fn).lower(*args).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    return float(ca.get("flops", 0.0))


def chunk_flops(cfg: Config, env, fns, learner) -> float:
    """FLOPs of one chunk for one seed (seeds multiply it): cycles x (policy updates + discriminator updates +
    the rollout's policy forward passes). The environment's own arithmetic (and C MuJoCo
    behind a callback) is not counted."""
    one = jax.tree.map(lambda x: x[0], learner)
    key = jax.random.PRNGKey(0)
    per_cycle = cfg.updates_per_cycle * _flops(fns.update_one, one, key)
    if cfg.uses_disc and cfg.disc_updates_per_cycle:
        per_cycle += cfg.disc_updates_per_cycle * _flops(fns.disc_update_one, one, key)
    if cfg.uses_env:
        n = cfg.n_envs * env.horizon
        per_cycle += _flops(fns.policy, one, jnp.zeros((n, env.obs_dim)), jnp.zeros((n, env.goal_dim)))
    return per_cycle * cfg.cycles_per_chunk


_PEAK: dict = {}


def matmul_peak(batch: int, width: int, steps: int = 512, repeats: int = 5) -> float:
    """This machine's dense-matmul rate (FLOP/s) at one layer's size: a jitted scan of
    ``steps`` dependent (batch x width) @ (width x width) float32 products (an orthogonal
    matrix, so values stay bounded), median of ``repeats`` timed calls after a warm-up."""
    if (batch, width) in _PEAK:
        return _PEAK[(batch, width)]
    w, _ = jnp.linalg.qr(jax.random.normal(jax.random.PRNGKey(0), (width, width)))
    x = jax.random.normal(jax.random.PRNGKey(1), (batch, width))
    fn = jax.jit(lambda x, w: jax.lax.scan(lambda c, _: (c @ w, None), x, None, length=steps)[0])
    jax.block_until_ready(fn(x, w))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(x, w))
        times.append(time.perf_counter() - t)
    _PEAK[(batch, width)] = 2.0 * batch * width * width * steps / statistics.median(times)
    return _PEAK[(batch, width)]


def _rss_mib() -> float:
    import resource
    import sys

    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024 * 1024) if sys.platform == "darwin" else r / 1024  # bytes on macOS, KiB on Linux


_FLOPS: dict = {}


def bench_one(cfg: Config, repeats: int = 3, flops: bool = True) -> dict:
    env = make_env(cfg)
    demos = generate(env, cfg.n_demos, seed=cfg.demo_seed) if cfg.uses_demos else None
    fns = make_train(cfg, env, demos)
    learner = fns.init(jnp.arange(cfg.seeds))
    jax.block_until_ready(learner)
    t0 = time.perf_counter()
    compiled = fns.chunk_fn.lower(learner, fns.hyper).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    if flops:  # per seed, the same for every seed count: counted once per configuration
        k = dataclasses.replace(cfg, seeds=1)
        if k not in _FLOPS:
            _FLOPS[k] = chunk_flops(cfg, env, fns, learner)
        fl = _FLOPS[k] * cfg.seeds
    learner, _ = compiled(learner, fns.hyper)  # warm-up
    jax.block_until_ready(learner)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        learner, info = compiled(learner, fns.hyper)
        jax.block_until_ready(info)
        times.append(time.perf_counter() - t)
    dt = statistics.median(times)
    upd = cfg.cycles_per_chunk * cfg.updates_per_cycle * cfg.seeds
    steps = cfg.cycles_per_chunk * (cfg.n_envs * env.horizon if cfg.uses_env else 0) * cfg.seeds
    disc = cfg.cycles_per_chunk * cfg.disc_updates_per_cycle * cfg.seeds if cfg.uses_disc else 0
    # padded_seeds > seeds: rows repeating the last seed fill the last device; they are computed and
    # held in memory (mem_mib) but not counted in the rates, gflops or peak_frac
    row = {"env": cfg.env, "algo": cfg.algo, "seeds": cfg.seeds, "padded_seeds": padded_seeds(cfg),
           "devices": len(seed_devices(cfg)), "n_envs": cfg.n_envs,
           "batch": f"{cfg.batch_size}+{cfg.expert_batch_size}" if cfg.uses_bc or cfg.expert_replay_on else str(cfg.batch_size),
           "hidden": "x".join(map(str, cfg.hidden)),
           "updates_per_cycle": cfg.updates_per_cycle,
           "disc_updates_per_cycle": cfg.disc_updates_per_cycle if cfg.uses_disc else 0,
           "compile_s": round(compile_s, 2), "chunk_s": round(dt, 3),
           "updates_per_s": round(upd / dt, 1), "disc_updates_per_s": round(disc / dt, 1),
           "env_steps_per_s": round(steps / dt, 1)}
    if flops:
        peak = matmul_peak(cfg.batch_size, max(cfg.hidden)) * row["devices"]  # one device's rate, per device used
        row.update(gflop_per_chunk=round(fl / 1e9, 3), gflops=round(fl / dt / 1e9, 2),
                   peak_gflops=round(peak / 1e9, 2), peak_frac=round(fl / dt / peak, 3))
    # device memory of the compiled chunk: arguments (learner, replay) + outputs + scratch,
    # less what donation aliases; and the process's peak resident set so far
    dev = mem.argument_size_in_bytes + mem.output_size_in_bytes - mem.alias_size_in_bytes + mem.temp_size_in_bytes
    row.update(mem_mib=round(dev / 2**20, 1), temp_mib=round(mem.temp_size_in_bytes / 2**20, 1),
               rss_peak_mib=round(_rss_mib(), 1))
    return row


def run_bench(cfg: Config, seeds: list[int], repeats: int = 3, flops: bool = True) -> list[dict]:
    return [bench_one(dataclasses.replace(cfg, seeds=s), repeats, flops) for s in seeds]


COLS = ["algo", "seeds", "devices", "n_envs", "batch", "hidden", "updates_per_cycle", "disc_updates_per_cycle", "compile_s",
        "updates_per_s", "disc_updates_per_s", "env_steps_per_s", "gflops", "peak_gflops", "peak_frac",
        "mem_mib", "rss_peak_mib"]


def markdown(rows: list[dict], cols: list[str] | None = None) -> str:
    cols = [c for c in (cols or COLS) if any(c in r for r in rows)]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out)


def write(out: str, res: dict, text: str) -> None:
    """``res`` as JSON at ``out`` and ``text`` as its Markdown twin (same name, ``.md``)."""
    import os

    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w") as f:
        json.dump(res, f, indent=2)
    with open(os.path.splitext(out)[0] + ".md", "w") as f:
        f.write(text + "\n")


def machine() -> str:
    import os

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, {jax.devices()[0].platform}"


def main(env: str, algos: list[str], seeds: list[int], recipe: str, out: str | None, repeats: int,
         cycles: int, scale_envs: list[int] | None = None, flops: bool = True, devices: int = 0) -> dict:
    """The chunk table (each method x seed count), then the scaling curve over parallel envs
    (first method, one seed, one cycle per chunk). ``out``: JSON path; a Markdown twin is
    written next to it."""
    t_start = time.perf_counter()
    rows = []
    for algo in algos:
        cfg = resolve(env, recipe, ({"algo": algo, "cycles_per_chunk": cycles, "devices": devices},))
        rows += run_bench(cfg, seeds, repeats, flops)
        print(markdown(rows[-len(seeds):]), flush=True)
    scaling = []
    for n in scale_envs or []:
        # greedy envs (no noise) cost what exploring ones cost; a recipe's would not fit a 1-env point
        cfg = resolve(env, recipe, ({"algo": algos[0], "n_envs": n, "cycles_per_chunk": 1, "seeds": 1, "greedy_envs": 0},))
        scaling.append(bench_one(cfg, repeats, flops=False))
        r = scaling[-1]
        print(f"n_envs {n:5d}: {r['env_steps_per_s']:>12,.0f} env steps/s, {r['updates_per_s']:>8,.0f} updates/s, "
              f"compile {r['compile_s']} s, {r['mem_mib']} MiB", flush=True)
    head = (f"machine: {machine()}\nenv: {env}, recipe: {recipe}, {cycles} cycles per timed chunk, "
            f"median of {repeats} after a warm-up; total {time.perf_counter() - t_start:.0f} s")
    text = head + "\n\n" + markdown(rows)
    if scaling:
        text += (f"\n\nScaling over parallel envs ({algos[0]}, 1 seed, 1 cycle of {scaling[0]['updates_per_cycle']} "
                 "updates per chunk):\n\n" + markdown(scaling, ["n_envs", "compile_s", "chunk_s", "env_steps_per_s",
                                                                 "updates_per_s", "mem_mib", "rss_peak_mib"]))
    print("\n" + text)
    res = {"machine": machine(), "env": env, "recipe": recipe, "cycles": cycles, "repeats": repeats,
           "rows": rows, "scaling_envs": scaling}
    if out:
        write(out, res, text)
    return res


# ---------------------------------------------------------------------------------------
# Environment throughput alone: one jitted horizon of N parallel envs (random actions)
# ---------------------------------------------------------------------------------------
def env_steps_one(env_name: str, physics: str, n: int, repeats: int = 3) -> dict:
    """Env steps/s of ``n`` parallel episodes of ``env_name`` on ``physics``, stepped in one
    jitted ``scan`` over the horizon (uniform random actions; resets excluded)."""
    from gcil_jax.envs import make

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
        write(out, {"machine": machine(), "rows": rows},
              f"machine: {machine()}\nenv steps/s, median of {repeats} after a warm-up\n\n" + markdown(rows, cols))
    return rows
