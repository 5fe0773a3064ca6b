"""Goal-conditioned environments for gcil-jax."""
from gcil_jax.envs.base import EnvState, GoalEnv, auto_reset_step
from gcil_jax.envs.block_pusher import BlockPusher
from gcil_jax.envs.fetch import FetchPickAndPlace, FetchStackTwo
from gcil_jax.envs.four_rooms import FourRooms

REGISTRY = {"four_rooms": FourRooms, "block_pusher": BlockPusher, "fetch_pick_and_place": FetchPickAndPlace,
            "fetch_stack_two": FetchStackTwo}


def make(name: str, **options) -> GoalEnv:
    """Build a registered environment by name (``options`` go to its constructor)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown env {name!r}; available: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name](**options)


__all__ = ["EnvState", "GoalEnv", "FourRooms", "BlockPusher", "FetchPickAndPlace", "FetchStackTwo", "REGISTRY", "make", "auto_reset_step"]
