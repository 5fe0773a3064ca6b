"""gcil-jax: goal-conditioned imitation learning as one fused, jitted JAX pipeline."""
import os as _os
import sys as _sys

# XLA-CPU's fusion emitters slow the learner (and MJX by orders of magnitude); they must be
# switched off before jax is imported.  Respect a user's explicit XLA_FLAGS.
if "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

# One XLA CPU device per core (at most 8), so that a multi-seed run can split its seeds over
# the cores (XLA-CPU runs one device's small matmuls on one core).  Single-seed programs use
# device 0 as before.  Respect a user's JAX_NUM_CPU_DEVICES.
_cores = len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else (_os.cpu_count() or 1)  # macOS: no affinity
_os.environ.setdefault("JAX_NUM_CPU_DEVICES", str(max(1, min(_cores, 8))))

# Offscreen MuJoCo rendering (gcil-jax render, render_mode="rgb_array") without a display:
# EGL, chosen before mujoco is first imported.  Respect a user's MUJOCO_GL.
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"


def load_policy(run_dir: str, checkpoint: "str | int" = "best", seed_index: int = 0):
    """A trained policy from a run directory (see :mod:`gcil_jax.policy`)."""
    from gcil_jax.policy import load_policy as _load

    return _load(run_dir, checkpoint=checkpoint, seed_index=seed_index)


GYM_IDS = {"four_rooms": "gcil_jax/FourRooms-v0", "block_pusher": "gcil_jax/BlockPusher-v0",
           "fetch_pick_and_place": "gcil_jax/FetchPickAndPlace-v0", "fetch_stack_two": "gcil_jax/FetchStackTwo-v0"}


def register_gymnasium() -> None:
    """Register every task with Gymnasium (``gymnasium.make(GYM_IDS[name], **task_options)``;
    see :mod:`gcil_jax.envs.gym_adapter`).  Nothing is built until ``make``."""
    import gymnasium

    for name, env_id in GYM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="gcil_jax.envs.gym_adapter:GoalEnvAdapter", kwargs={"task": name})


# ``import gcil_jax`` registers the Gymnasium ids (as gymnasium-robotics does), except in the
# ``gcil-jax`` command itself, which never makes a Gymnasium env and starts faster without it.
if _os.path.basename(_sys.argv[0] if _sys.argv else "") != "gcil-jax":
    try:
        register_gymnasium()
    except ImportError:  # gymnasium is not installed
        pass
