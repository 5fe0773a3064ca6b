"""Seconds to a compiled chunk: traced (jax's persistent cache only) against the exported
program (gcil_jax/aot.py), cold and warm, each in a fresh process.

    python benchmarks/compile_once.py [--env four_rooms] [--recipe NAME]

Runs four processes, alternating: traced cold, exported cold (each in a fresh cache folder),
then traced warm and exported warm (the same folders again), and prints the four times.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def one(env: str, recipe: str | None, mode: str) -> dict:
    from gcil_jax import compile_cache

    compile_cache.enable()
    import jax
    import jax.numpy as jnp

    from gcil_jax import aot, recipes
    from gcil_jax import hyper as hp
    from gcil_jax.config import make_env
    from gcil_jax.runs import build, seed_ids

    cfg = recipes.resolve(env, recipe, ())
    task = make_env(cfg)
    task, demos, fns = build(cfg, task, rows=[hp.resolve(cfg, task)])
    learner = fns.init(jnp.asarray(seed_ids(cfg)))
    jax.block_until_ready(learner)
    t = time.perf_counter()
    if mode == "traced":
        fns.chunk_fn.lower(learner, fns.hyper).compile()
        how = "traced"
    else:
        _, how = aot.chunk(fns, cfg, learner, demos)
    return {"mode": mode, "how": how, "seconds": round(time.perf_counter() - t, 2)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="four_rooms")
    p.add_argument("--recipe", default=None)
    p.add_argument("--one", choices=("traced", "exported"), help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.one:
        print(json.dumps(one(a.env, a.recipe, a.one)))
        return
    dirs = {m: tempfile.mkdtemp(prefix=f"gcil-compile-{m}-") for m in ("traced", "exported")}
    for run in ("cold", "warm"):
        for mode, d in dirs.items():
            cmd = [sys.executable, __file__, "--env", a.env, "--one", mode] + (["--recipe", a.recipe] if a.recipe else [])
            out = subprocess.run(cmd, env=dict(os.environ, GCIL_JAX_CACHE_DIR=d), capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"{run:4s} {mode:8s} ({r['how']}): {r['seconds']:.2f} s")


if __name__ == "__main__":
    main()
