"""Several processes, one program: the row axis (seeds, sweep points) over every process's devices.

JAX runs multi-process programs as one Python process per host (or per GPU), each driving
its own devices; :func:`initialize` joins them with ``jax.distributed`` (from flags, the
``JAX_COORDINATOR_ADDRESS`` / ``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID`` variables, or a
SLURM / Open MPI job, which JAX detects).  The compiled chunk needs no communication: each
device trains its own rows.  Between chunks the driver gathers the small metric dicts to
every process (:func:`gather`; CPU processes talk over gloo); process 0 alone writes the run
directory (metrics, plots, checkpoints), and a checkpoint holds every row in full, so it
resumes on any number of processes.
"""
from __future__ import annotations

import os

import jax
import numpy as np

ENV = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None,
               auto: bool = False) -> bool:
    """Join the processes of a multi-process run (before any JAX computation).  Explicit
    arguments win, then the ``JAX_*`` variables; with ``auto`` and neither, JAX detects a SLURM
    or Open MPI job.  Returns whether this is a multi-process run; nothing is done (False)
    when none of them is given."""
    coordinator = coordinator or os.environ.get(ENV[0])
    num_processes = num_processes if num_processes is not None else _int_env(ENV[1])
    process_id = process_id if process_id is not None else _int_env(ENV[2])
    if coordinator is None and num_processes is None and process_id is None and not auto:
        return False
    given = [coordinator is not None, num_processes is not None, process_id is not None]
    if any(given) and not all(given):
        raise ValueError("a multi-process run needs the coordinator address, the number of processes and this "
                         "process's id together (--coordinator HOST:PORT --num-processes N --process-id I, or "
                         f"{', '.join(ENV)})")
    if num_processes is not None and not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id {process_id} must be in [0, {num_processes})")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU processes gather the metrics over gloo
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
    return jax.process_count() > 1


def _int_env(name: str) -> int | None:
    v = os.environ.get(name)
    if v is None or v == "":
        return None
    try:
        return int(v)
    except ValueError:
        raise ValueError(f"${name} must be an integer, got {v!r}") from None


def multi() -> bool:
    return jax.process_count() > 1


def is_main() -> bool:
    """Whether this process writes the run directory (process 0)."""
    return jax.process_index() == 0


def gather(tree):
    """``tree`` (arrays sharded over every process's devices) as NumPy, whole, on every process."""
    if not multi():
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))


def first(x) -> int:
    """A counter every row holds alike (env steps, updates): read from a shard of this process."""
    return int(np.asarray(x.addressable_shards[0].data).reshape(-1)[0]) if isinstance(x, jax.Array) else int(np.asarray(x)[0])


def agree(flag: bool) -> bool:
    """Process 0's ``flag`` on every process (a stop request, say), so that all stop together."""
    if not multi():
        return flag
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.int32(flag)))


def put(x: np.ndarray, sharding) -> jax.Array:
    """A whole host array (the same on every process) placed with ``sharding``."""
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])
