"""gcil-jax: goal-conditioned imitation learning as one fused, jitted JAX pipeline."""
import os as _os

# XLA-CPU's fusion emitters slow the learner (and MJX by orders of magnitude); they must be
# switched off before jax is imported.  Respect a user's explicit XLA_FLAGS.
if "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

# One XLA CPU device per core (at most 8), so that a multi-seed run can split its seeds over
# the cores (XLA-CPU runs one device's small matmuls on one core).  Single-seed programs use
# device 0 as before.  Respect a user's JAX_NUM_CPU_DEVICES.
_cores = len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else (_os.cpu_count() or 1)  # macOS: no affinity
_os.environ.setdefault("JAX_NUM_CPU_DEVICES", str(max(1, min(_cores, 8))))

__version__ = "0.1.0"
