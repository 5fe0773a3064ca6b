"""Run configuration: one frozen dataclass, resolved before tracing.

Every field is static for the compiled chunk, so a run compiles once.  Three schedule
presets exist: ``paper`` (1 rollout + 200 updates per cycle, 250 cycles = one 75k-step
iteration, as in the authors' code), ``fast`` (more parallel envs per cycle, fewer
updates per env step, 2 x 64 networks: reaches coverage sooner in wall-clock time on a
CPU; the benchmarks' and figures' preset) and ``tuned`` (the default: ``fast`` with 2 x 128
networks, linearly decayed learning rates and D trained on agent samples without
hindsight).  See README, "Schedules".
"""
from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

ALGOS = ("goalgail", "gail", "her", "bc", "bc_her")
ENV_ALGOS = ("her", "bc_her", "gail", "goalgail")  # algorithms that collect environment data
DEMO_ALGOS = ("bc", "bc_her", "gail", "goalgail")  # algorithms that read demonstrations
DISC_ALGOS = ("gail", "goalgail")  # algorithms with a discriminator reward
BC_ALGOS = ("bc", "bc_her")  # algorithms with a behaviour-cloning loss (need expert actions)
DISC_INPUTS = ("sg", "ssg", "sag")
REWARD_MIXES = ("original", "paper", "capped")
PHYSICS = ("auto", "mjx", "mujoco")
PUSHER_DYNAMICS = ("authors", "light")  # envs.block_pusher.DYNAMICS (checked by a test)
LR_DECAYS = ("none", "linear", "cosine")
TRAIN_SUCCESS = ("threshold", "exact")
NET_INITS = ("lecun", "glorot", "orthogonal")
GOAL_NORMS = ("achieved", "desired", "auto")

SCHEDULES: dict[str, dict] = {
    # The authors' schedule and sizes: cycles_per_iter * n_envs * horizon = 75k Four Rooms
    # env steps and 50k policy updates per iteration; 2 x 256 networks; Adam 1e-4.
    "paper": dict(n_envs=1, updates_per_cycle=200, disc_updates_per_cycle=100, cycles_per_chunk=25,
                  chunks_per_iter=10, hidden=(256, 256), disc_hidden=(256, 256), actor_lr=1e-4,
                  critic_lr=1e-4, delta=0.1, lr_decay="none", disc_relabel_p=0.0,
                  # the authors' initialisers and goal normaliser (docs/HISTORY.md, "Session 6": 3 seeds,
                  # 0.56 coverage at 150k env steps against 0.33 with flax's lecun init)
                  net_init="glorot", disc_init="orthogonal", goal_norm="auto",
                  # the authors' logged reward, w_task = 0 (docs/HISTORY.md, "Session 7": 3 seeds, 0.59 / 0.67
                  # at 75k / 150k env steps against 0.30 / 0.56 with Algorithm 1's mix)
                  reward_mix="original"),
    # Tuned for wall-clock time on a 2-core CPU (README, "Schedules"): the preset of the
    # benchmarks and of experiments/ (2 x 64 networks, constant learning rates).
    "fast": dict(n_envs=8, updates_per_cycle=100, disc_updates_per_cycle=50, cycles_per_chunk=5,
                 chunks_per_iter=5, hidden=(64, 64), disc_hidden=(64, 64), actor_lr=1e-3, critic_lr=1e-3,
                 delta=0.3, lr_decay="none", disc_relabel_p=None, net_init="lecun", disc_init="lecun",
                 goal_norm="achieved", reward_mix="paper"),
    # The training default: `fast`'s data and update rate with 2 x 128 networks, the
    # actor/critic learning rates decayed linearly to 0 over the run and D trained on agent
    # samples without hindsight (README, "Schedules": all five Four Rooms goalGAIL seeds
    # reach 0.8, best 0.831 +- 0.018, final 0.766 +- 0.036 at 2.4M env steps, against
    # 0.54 +- 0.05 for `fast` at 1.8M).
    "tuned": dict(n_envs=8, updates_per_cycle=100, disc_updates_per_cycle=50, cycles_per_chunk=5,
                  chunks_per_iter=5, hidden=(128, 128), disc_hidden=(128, 128), actor_lr=1e-3,
                  critic_lr=1e-3, delta=0.3, lr_decay="linear", disc_relabel_p=0.0, net_init="lecun",
                  disc_init="lecun", goal_norm="achieved", reward_mix="paper"),
}

# Per-task departures from a preset, from the authors' code (REFERENCE.md): on Fetch a cycle made
# 40 policy and 20 discriminator updates per 100-step rollout instead of 200 and 100.
_FETCH_PAPER = dict(updates_per_cycle=40, disc_updates_per_cycle=20)
# Pick & Place also takes the rest of the authors' Fetch settings (docs/HISTORY.md, "Session 12: the authors' 50-step window on Pick & Place"): discount
# 0.99, expert goals relabeled with p 0.8, expert transitions in the Q batch (their
# `sample_expert`, for every method that has demos), episodes kept to T and only their first 50
# steps sampled (gym's TimeLimit in their rollouts), and a discriminator without a gradient
# penalty: REFERENCE.md's unit-gradient penalty (weight 10; the paper names none) caps the logit
# gap between inputs a few centimetres apart at a few tenths on Fetch, and goalGAIL stayed at the
# start-state level under it in every variant tried (sessions 9-14), while without it it follows
# the authors' curve (docs/HISTORY.md, "Session 14").  `--gp-weight 10` restores it.
_PNP_PAPER = dict(_FETCH_PAPER, gamma=0.99, expert_relabel_p=0.8, expert_replay=True, full_episodes=True,
                  sample_window=50, gp_weight=0.0)
SCHEDULE_ENV: dict[str, dict[str, dict]] = {
    "paper": {"fetch_pick_and_place": _PNP_PAPER, "fetch_stack_two": _FETCH_PAPER},
}


def schedule_preset(name: str, env: str) -> dict:
    """The fields schedule ``name`` sets for task ``env``."""
    if name not in SCHEDULES:
        raise ValueError(f"unknown schedule {name!r}; choose from {', '.join(SCHEDULES)}")
    return {**SCHEDULES[name], **SCHEDULE_ENV.get(name, {}).get(env, {})}


# Fields added after runs were first saved, with the value those older runs used.
LEGACY: dict[str, Any] = {"lr_decay": "none", "lr_final": 0.0, "disc_relabel_p": None, "expert_replay": False,
                          "train_success": "threshold", "net_init": "lecun", "disc_init": "lecun",
                          "goal_norm": "achieved", "full_episodes": False,
                          "pusher_dynamics": "light", "sample_window": 0}


@dataclasses.dataclass(frozen=True)
class Config:
    # what to run
    env: str = "four_rooms"
    walls: str = "slide"  # four_rooms: "slide" along walls (default) or "refuse" (REFERENCE.md)
    # block_pusher: "authors" (default; fitted to the authors' simulation, the block creeps ~0.057
    # per full push) or "light" (the default before session 11: the block moves ~0.10 per push)
    # (envs/block_pusher.py)
    pusher_dynamics: str = "authors"
    physics: str = "auto"  # MuJoCo tasks: "mjx", "mujoco" (C, via callback) or "auto" (mujoco on CPU)
    algo: str = "goalgail"
    seed: int = 0
    seeds: int = 1
    # at most this many devices the seeds are split over (each runs its share of the vmapped
    # seeds; one CPU device per core, see gcil_jax/__init__.py; at most --seeds), the fewest
    # that give each the smallest share, ceil(seeds / devices); a count that does not divide
    # --seeds repeats the last seed to fill the last device; 0: all of this machine's.  A
    # resource setting: a seed's numbers match the unsplit run's up to float rounding, and
    # --resume may change it.
    devices: int = 0
    total_steps: int = 2_400_000  # env steps (gradient updates for algo=bc)
    # schedule
    schedule: str = "tuned"
    n_envs: int = 8
    updates_per_cycle: int = 100
    cycles_per_chunk: int = 5
    chunks_per_iter: int = 5
    # DDPG
    hidden: tuple[int, ...] = (128, 128)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    lr_decay: str = "linear"  # actor/critic learning rates over the run: none, linear or cosine to lr_final
    lr_final: float = 0.0  # final learning rate as a fraction of the initial one
    net_init: str = "lecun"  # actor/critic weights: lecun (flax default), glorot (TF1's, the authors'), orthogonal
    polyak: float = 0.95
    polyak_per_update: bool = False  # False: once per cycle (the authors' code)
    # TD3's remedies for an actor that climbs the critic's over-estimates (not in the paper
    # or the authors' code): two critics with the smaller one's value as the target
    # (clipped double Q; the actor climbs the first), and Gaussian noise of this std,
    # clipped at 2.5 std, on the target action (target policy smoothing; TD3: 0.2).
    twin_q: bool = False
    target_noise: float = 0.0
    batch_size: int = 256
    expert_batch_size: int = 96
    random_eps: float = 0.3
    noise_eps: float = 0.15
    action_l2: float = 0.0
    norm_clip: float = 5.0
    # what the goal normaliser's running stats are fed: "achieved", every achieved goal of
    # each episode plus its goal; "desired", each episode's desired goal, once per stored
    # transition (the authors' GAIL/goalGAIL, whose normaliser saw goals drawn without
    # hindsight); "auto", desired for gail/goalgail and achieved for the others.
    goal_norm: str = "achieved"
    gamma: float | None = None  # None: the task's (Four Rooms 1 - 1/T, Block Pusher 0.99, Fetch 0.98)
    # replay and hindsight
    buffer_episodes: int = 0  # 0: 1e6 transitions' worth of episodes
    relabel_p: float = 0.8
    expert_relabel: bool = True
    expert_relabel_p: float = 1.0  # Algorithm 1 relabels every expert transition
    # expert transitions (expert_batch_size of them, relabeled like D's) join the agent's in
    # the critic and actor-Q batch (Algorithm 1 fits Q on both; the authors' code did so for
    # bc_her, gail and goalgail).  Needs expert actions: Q(s, a, g).
    expert_replay: bool = False
    # Keep every episode's T transitions in the agent's buffer and the built-in demos instead of
    # ending it at its first success.  Transitions past a success are then sampled too (they
    # still count as successes where the goal is met).  The authors' Fetch runs did this: their
    # episodes ended only at gym's TimeLimit, not at the goal; their Four Rooms and Block Pusher
    # envs ended episodes at the goal (the default, False).  A --demos file's lengths are used
    # as given.
    full_episodes: bool = False
    # Sample only the first W steps of each agent episode and demo (0: all of the part above).
    # The authors' Fetch runs: gym registers FetchPickAndPlace with a 50-step TimeLimit, their
    # rollouts ran 100 steps and marked `done` from step 50 on, and their sampler drew t (and
    # future goals) only up to the first `done`, so the learner saw steps 0-49 of every
    # 100-step rollout: --full-episodes --sample-window 50.
    sample_window: int = 0
    # demonstrations
    n_demos: int = 20
    demo_seed: int = 0  # built-in demos; independent of the training seeds
    demo_eps: float = 0.0  # built-in demos from a sub-optimal expert: random-action prob
    demo_sigma: float = 0.0  # ... and Gaussian action noise
    demos: str | None = None
    # BC
    bc_beta: float = 0.1
    bc_anneal: float = 0.9
    bc_anneal_every: int = 250  # rollouts
    q_filter: bool = False
    # discriminator (gail, goalgail)
    disc_input: str = "ssg"  # (s, s', g) as in the authors' code: state-only
    disc_hidden: tuple[int, ...] = (128, 128)
    disc_init: str = "lecun"  # D's weights: lecun (flax default) or orthogonal (gain 1, the authors' D), glorot
    disc_lr: float = 1e-3
    disc_updates_per_cycle: int = 50  # paper schedule: 100 per 200 policy updates
    disc_batch_size: int = 256  # agent and expert samples each
    disc_norm: bool = False  # feed D normalised states/goals (the authors' D saw raw inputs)
    # hindsight relabeling probability of the agent samples D is trained on; None: the
    # policy's (relabel_p for goalgail, 0 for gail).  The authors' code drew D's agent
    # samples without hindsight (0), the default.
    disc_relabel_p: float | None = 0.0
    gp_weight: float = 10.0  # 0 switches the gradient penalty off
    # what counts as a training success (the indicator reward and the episode's termination)
    # for a sampled transition and its (relabeled) goal: "threshold", the task's success test
    # (Four Rooms: within 1.0); "exact", only g == the next achieved goal, the paper's
    # 1[s_{t+1} == g] (the authors' Block Pusher code, her_use_eps=False).  Evaluation always
    # uses the task's test.
    train_success: str = "threshold"
    # paper: (1-delta)*1[success] + delta*log D; original: delta*log D (w_task=0);
    # capped: 1[success] + delta*log D with critic targets capped at 0, so a success's
    # target is 0 whatever D says (the authors' Fetch code: PnPEnv's goal_weight 1 in the
    # reward, the variant's goal_weight 0 as the clip)
    reward_mix: str = "paper"
    delta: float = 0.3
    delta_anneal: float = 1.0  # x per iteration; 1 = off (as in the logged runs)
    # evaluation
    eval_noise: float = 0.0

    @property
    def uses_env(self) -> bool:
        return self.algo in ENV_ALGOS

    @property
    def uses_demos(self) -> bool:
        return self.algo in DEMO_ALGOS

    @property
    def uses_bc(self) -> bool:
        return self.algo in BC_ALGOS

    @property
    def uses_disc(self) -> bool:
        return self.algo in DISC_ALGOS

    @property
    def needs_actions(self) -> bool:
        """Whether expert actions are read anywhere (BC losses, an (s,a,g) discriminator, or
        expert transitions in the critic's batch)."""
        return self.uses_bc or (self.uses_disc and self.disc_input == "sag") or self.expert_replay_on

    @property
    def expert_replay_on(self) -> bool:
        """Whether expert transitions join the critic/actor batch (env algorithms with demos)."""
        return self.expert_replay and self.uses_env and self.uses_demos

    @property
    def goal_norm_desired(self) -> bool:
        """Whether the goal normaliser is fed desired goals only (``goal_norm`` resolved)."""
        return self.goal_norm == "desired" or (self.goal_norm == "auto" and self.uses_disc)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Config":
        if not isinstance(d, dict):
            raise ValueError(f"a config must be a JSON object of fields, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown config keys: {', '.join(sorted(unknown))}")
        # a run saved before a field existed behaved as these values, whatever today's default
        d = {**{k: v for k, v in LEGACY.items() if k not in d}, **d}
        for k in ("hidden", "disc_hidden"):
            if isinstance(d.get(k), list):
                d[k] = tuple(d[k])
        return cls(**d)._check_types()

    def _check_types(self) -> "Config":
        """Each field has its default's type (a saved or hand-written config.json may not);
        every number is finite."""
        for f in dataclasses.fields(self):
            v, d = getattr(self, f.name), f.default
            if v is None and "None" in str(f.type):
                continue
            if isinstance(d, bool):
                ok, what = isinstance(v, bool), "true or false"
            elif isinstance(d, int):
                ok, what = isinstance(v, int) and not isinstance(v, bool), "an integer"
            elif isinstance(d, tuple):
                ok = isinstance(v, tuple) and all(isinstance(h, int) and not isinstance(h, bool) for h in v)
                what = "a list of integers"
            elif isinstance(d, str) or f.name == "demos":
                ok, what = isinstance(v, str), "a string"
            else:  # float fields (some default to None)
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                what = "a finite number"
            if not ok:
                raise ValueError(f"{f.name.replace('_', '-')} must be {what}, got {v!r}")
        return self

    def validate(self) -> "Config":
        from envs import REGISTRY

        self._check_types()
        if self.env not in REGISTRY:
            raise ValueError(f"unknown env {self.env!r}; choose from {', '.join(sorted(REGISTRY))}")
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose from {', '.join(ALGOS)}")
        if self.schedule not in SCHEDULES and self.schedule != "custom":
            raise ValueError(f"unknown schedule {self.schedule!r}; choose from {', '.join(SCHEDULES)}")
        if self.devices < 0:
            raise ValueError(f"devices must be >= 0 (0: automatic), got {self.devices}")
        for name in ("seeds", "n_envs", "updates_per_cycle", "cycles_per_chunk", "chunks_per_iter",
                     "batch_size", "expert_batch_size", "n_demos", "total_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        for name in ("relabel_p", "expert_relabel_p", "random_eps", "polyak"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name.replace('_', '-')} must be in [0, 1], got {getattr(self, name)}")
        if self.gamma is not None and not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        if self.disc_relabel_p is not None and not 0.0 <= self.disc_relabel_p <= 1.0:
            raise ValueError(f"disc-relabel-p must be in [0, 1], got {self.disc_relabel_p}")
        if self.pusher_dynamics not in PUSHER_DYNAMICS:
            raise ValueError(f"unknown pusher-dynamics {self.pusher_dynamics!r}; choose from {', '.join(PUSHER_DYNAMICS)}")
        if self.physics not in PHYSICS:
            raise ValueError(f"unknown physics {self.physics!r}; choose from {', '.join(PHYSICS)}")
        if self.lr_decay not in LR_DECAYS:
            raise ValueError(f"unknown lr-decay {self.lr_decay!r}; choose from {', '.join(LR_DECAYS)}")
        if not 0.0 <= self.lr_final <= 1.0:
            raise ValueError(f"lr-final must be in [0, 1], got {self.lr_final}")
        if self.disc_input not in DISC_INPUTS:
            raise ValueError(f"unknown disc-input {self.disc_input!r}; choose from {', '.join(DISC_INPUTS)}")
        for name, allowed in (("net_init", NET_INITS), ("disc_init", NET_INITS), ("goal_norm", GOAL_NORMS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"unknown {name.replace('_', '-')} {getattr(self, name)!r}; choose from {', '.join(allowed)}")
        if self.train_success not in TRAIN_SUCCESS:
            raise ValueError(f"unknown train-success {self.train_success!r}; choose from {', '.join(TRAIN_SUCCESS)}")
        if self.reward_mix not in REWARD_MIXES:
            raise ValueError(f"unknown reward-mix {self.reward_mix!r}; choose from {', '.join(REWARD_MIXES)}")
        if self.sample_window < 0:
            raise ValueError(f"sample-window must be >= 0 (0: no cap), got {self.sample_window}")
        if self.disc_updates_per_cycle < 0 or self.disc_batch_size < 1:
            raise ValueError("disc-updates-per-cycle must be >= 0 and disc-batch-size >= 1")
        if any(h < 1 for h in self.hidden) or any(h < 1 for h in self.disc_hidden):
            raise ValueError("hidden layer sizes must be >= 1")
        for name in ("actor_lr", "critic_lr", "disc_lr", "norm_clip"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name.replace('_', '-')} must be > 0, got {getattr(self, name)}")
        for name in ("delta", "noise_eps", "target_noise", "action_l2", "bc_beta", "gp_weight", "demo_sigma",
                     "eval_noise", "buffer_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}")
        for name in ("demo_eps", "bc_anneal", "delta_anneal"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name.replace('_', '-')} must be in [0, 1], got {getattr(self, name)}")
        if self.bc_anneal_every < 1:
            raise ValueError(f"bc-anneal-every must be >= 1, got {self.bc_anneal_every}")
        return self


def make_env(cfg: "Config"):
    from envs import make

    if cfg.env == "four_rooms":
        return make(cfg.env, walls=cfg.walls)
    physics = None if cfg.physics == "auto" else cfg.physics
    if cfg.env == "block_pusher":
        return make(cfg.env, physics=physics, dynamics=cfg.pusher_dynamics)
    return make(cfg.env, physics=physics)


def with_schedule(cfg: Config, name: str) -> Config:
    """Return ``cfg`` with a named schedule preset (for ``cfg.env``) applied."""
    return dataclasses.replace(cfg, schedule=name, **schedule_preset(name, cfg.env))
