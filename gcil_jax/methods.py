"""The methods as a table: each name maps to the switches the training program reads.

This is the one place that knows what a method name means; everything else asks
``METHODS[cfg.algo]`` (or ``cfg.method``) for a switch.
"""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    summary: str
    uses_env: bool  # collects environment data: rollouts, a replay buffer, a critic
    uses_demos: bool  # reads demonstrations (an expert buffer)
    agent_hindsight: bool  # hindsight ("future") relabeling of the agent's own transitions
    disc_reward: bool  # a discriminator is trained and its log D enters the reward
    bc_loss: bool  # a behaviour-cloning term in the actor loss (needs expert actions)
    bc_annealed: bool  # the BC weight starts at bc_beta and is annealed; else it is 1 throughout
    authors_log: str | None  # the authors' logged curve of this method (experiments/reference), if any

    @property
    def expert_replay_allowed(self) -> bool:
        """Expert transitions can join the critic's batch: there is a critic and there are demos."""
        return self.uses_env and self.uses_demos

    @property
    def normalise_from_demos(self) -> bool:
        """No environment data: the observation/goal normaliser is fitted to the demonstrations."""
        return not self.uses_env


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("goalgail", "DDPG + HER + discriminator reward (Algorithm 1)", uses_env=True, uses_demos=True,
           agent_hindsight=True, disc_reward=True, bc_loss=False, bc_annealed=False, authors_log="gail_her"),
    Method("gail", "DDPG + discriminator reward, no hindsight relabeling of agent data", uses_env=True,
           uses_demos=True, agent_hindsight=False, disc_reward=True, bc_loss=False, bc_annealed=False,
           authors_log="gail"),
    Method("her", "DDPG + hindsight relabeling, no demonstrations", uses_env=True, uses_demos=False,
           agent_hindsight=True, disc_reward=False, bc_loss=False, bc_annealed=False, authors_log="her"),
    Method("bc", "goal-conditioned behaviour cloning on the demonstrations, no environment", uses_env=False,
           uses_demos=True, agent_hindsight=False, disc_reward=False, bc_loss=True, bc_annealed=False,
           authors_log=None),
    Method("bc_her", "DDPG + HER + an annealed behaviour-cloning loss", uses_env=True, uses_demos=True,
           agent_hindsight=True, disc_reward=False, bc_loss=True, bc_annealed=True, authors_log=None),
)}

ALGOS = tuple(METHODS)


def get(name: str) -> Method:
    if name not in METHODS:
        raise ValueError(f"unknown algo {name!r}; choose from {', '.join(ALGOS)}")
    return METHODS[name]
