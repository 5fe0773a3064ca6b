"""Seeds over devices: which devices a run's seeds are split over, and the split itself."""
from __future__ import annotations

from typing import Callable

import jax
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from gcil_jax.config import Config


def seed_devices(cfg: Config) -> list:
    """The local devices ``cfg.seeds`` are split over: the fewest that give each device a share
    of ``ceil(seeds / D)`` seeds, with ``D = cfg.devices`` or, with 0, as many as this machine
    has (at most the seed count).  When the count does not divide the seeds, the last seed is
    repeated to fill the last device (see :func:`padded_seeds`)."""
    devs = jax.devices()  # every process's, in a multi-process run (gcil_jax.distributed)
    if cfg.devices > len(devs):
        raise ValueError(f"--devices {cfg.devices}: this machine has {len(devs)} {devs[0].platform} device"
                         f"{'s' if len(devs) > 1 else ''}")
    if cfg.devices > cfg.seeds:
        raise ValueError(f"--devices {cfg.devices} is more than --seeds {cfg.seeds}")
    share = -(-cfg.seeds // (cfg.devices or min(len(devs), cfg.seeds)))
    # the fewest devices giving that share: none is left holding only repeated seeds
    # (--seeds 4 --devices 3 runs 2 + 2 on 2)
    used = devs[:-(-cfg.seeds // share)]
    if jax.process_count() > 1 and {d.process_index for d in used} != set(range(jax.process_count())):
        raise ValueError(f"{cfg.seeds} rows on {len(used)} of the {len(devs)} devices leave a process idle: train at "
                         f"least {len(devs)} rows (seeds x sweep points), or fewer processes")
    return used


def padded_seeds(cfg: Config) -> int:
    """The learner's seed axis: ``cfg.seeds`` rounded up to a multiple of the device count.
    Rows past ``cfg.seeds`` repeat the last seed (the same numbers, computed twice) and are
    dropped from every metric and checkpoint."""
    n = len(seed_devices(cfg))
    return -(-cfg.seeds // n) * n


def over_seeds(f: Callable, devices: list) -> Callable:
    """``f`` (vmapped over the leading seed axis of every argument and output) run with the
    seeds split evenly over ``devices``: each device runs ``f`` on its own share (its host
    callbacks too), with no communication between them."""
    if len(devices) == 1:
        return f
    mesh = Mesh(np.array(devices), ("seed",))
    spec = PartitionSpec("seed")
    # no collectives: each shard is a whole single-device program, so skip the replication checks
    # (they reject scans whose carry starts as a constant, like the rollouts' step counters)
    return jax.shard_map(f, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)


class SeedSplit:
    """The padded seed axis of one config: ``pad`` seed ids to fill the devices, ``real`` the
    real seeds' rows of an output, ``split`` a vmapped function spread over the devices."""

    def __init__(self, cfg: Config):
        self.devices, self.n_real = seed_devices(cfg), cfg.seeds
        self.extra = padded_seeds(cfg) - cfg.seeds

    def pad(self, tree):
        """``tree``'s leading axis (the real rows) filled up to the padded rows by repeating the last."""
        if not self.extra:
            return tree
        xp = lambda x: np if isinstance(x, np.ndarray) else jax.numpy  # noqa: E731  (host arrays stay on the host)
        return jax.tree.map(lambda x: xp(x).concatenate([x, xp(x).repeat(x[-1:], self.extra, 0)]), tree)

    def pad_count(self, n: int) -> int:
        """The padded row count for ``n`` real rows."""
        return n + self.extra

    def real(self, tree):
        return jax.tree.map(lambda x: x[:self.n_real], tree) if self.extra else tree

    def split(self, f: Callable) -> Callable:
        return over_seeds(f, self.devices)
