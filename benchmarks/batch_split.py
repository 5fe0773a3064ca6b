"""Does a single seed gain from splitting its update batch over the CPU's devices?

    python benchmarks/batch_split.py --hidden 256 --batch 256 --out benchmarks/batch_split.json
    taskset -c 0 python benchmarks/batch_split.py ...     # the same on one core, for the comparison

One seed's gradient step, the shape of the trainer's critic update (an MLP of
``--hidden`` x 2 on 30 inputs, mean squared error on a batch sampled from a device-resident
array, Adam), scanned ``--updates`` times inside one jitted program, two ways:

- ``one device``: the whole batch on one XLA CPU device (what a single-seed run does);
- ``split over N``: ``jax.shard_map`` over N devices, each sampling batch / N rows with its
  own key, the gradients averaged with ``lax.pmean`` (data parallelism; the parameters stay
  replicated, which the script checks bit for bit).

XLA's CPU backend already runs one device's matrix products on every core, so the split
has to beat intra-op threading, not one core.  Prints updates/s of each (best of
``--repeats`` timed runs after a warm-up) and writes them to ``--out``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

N_DEV = int(os.environ.get("N_DEVICES", "2"))
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                           f" --xla_force_host_platform_device_count={N_DEV} --xla_cpu_use_fusion_emitters=false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
from jax.sharding import Mesh, PartitionSpec  # noqa: E402

N_IN = 30


def init(key, sizes):
    return [(jax.random.normal(jax.random.fold_in(key, i), (a, b)) / np.sqrt(a), jnp.zeros(b))
            for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:]))]


def mlp(params, x):
    for i, (w, b) in enumerate(params):
        x = x @ w + b
        x = jax.nn.relu(x) if i < len(params) - 1 else x
    return x


def program(tx, data, batch: int, n_split: int, updates: int):
    """``updates`` Adam steps; with ``n_split`` > 1 each device takes batch / n_split rows."""

    def step(carry, key):
        params, opt = carry
        if n_split > 1:
            key = jax.random.fold_in(key, jax.lax.axis_index("data"))
        x = data[jax.random.randint(key, (batch // n_split,), 0, data.shape[0])]
        grads = jax.grad(lambda p: jnp.mean((mlp(p, x) - 1.0) ** 2))(params)
        if n_split > 1:
            grads = jax.lax.pmean(grads, "data")
        upd, opt = tx.update(grads, opt, params)
        return (optax.apply_updates(params, upd), opt), None

    def run(carry):
        return jax.lax.scan(step, carry, jax.random.split(jax.random.PRNGKey(2), updates))[0]

    if n_split == 1:
        return jax.jit(run)
    mesh = Mesh(np.array(jax.devices()[:n_split]), ("data",))
    spec = PartitionSpec()  # replicated parameters and optimiser state
    return jax.jit(jax.shard_map(run, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False))


def rate(f, carry, updates: int, repeats: int) -> float:
    jax.block_until_ready(f(carry))  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(carry))
        best = min(best, time.perf_counter() - t)
    return updates / best


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hidden", type=int, nargs="+", default=[128, 256])
    p.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    p.add_argument("--updates", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    data = jax.random.normal(jax.random.PRNGKey(1), (100_000, N_IN))
    tx = optax.adam(1e-3)
    rows = []
    for h in a.hidden:
        params = init(jax.random.PRNGKey(0), [N_IN, h, h, 1])
        carry = (params, tx.init(params))
        for b in a.batch:
            one = rate(program(tx, data, b, 1, a.updates), carry, a.updates, a.repeats)
            split_f = program(tx, data, b, N_DEV, a.updates)
            split = rate(split_f, carry, a.updates, a.repeats)
            out = split_f(carry)
            same = all(np.array_equal(np.asarray(x.addressable_shards[0].data), np.asarray(s.data))
                       for x in jax.tree.leaves(out) for s in x.addressable_shards[1:])
            row = {"hidden": h, "batch": b, "one_device": round(one), f"split_over_{N_DEV}": round(split),
                   "ratio": round(split / one, 2), "replicas_identical": same}
            rows.append(row)
            print(row, flush=True)
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"machine": f"{platform.machine()}, {os.cpu_count()} cores visible, "
                       f"{len(os.sched_getaffinity(0))} usable", "jax": jax.__version__, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
