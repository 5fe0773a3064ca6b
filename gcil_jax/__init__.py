"""gcil-jax: goal-conditioned imitation learning as one fused, jitted JAX pipeline."""
import os as _os

# XLA-CPU's fusion emitters slow the learner (and MJX by orders of magnitude); they must be
# switched off before jax is imported.  Respect a user's explicit XLA_FLAGS.
if "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

__version__ = "0.1.0"
