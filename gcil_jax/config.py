"""Run configuration: one frozen dataclass whose field metadata is the single source of truth.

Each field carries its section, help text, allowed choices and range.  From that metadata
come the ``gcil-jax train`` flags (grouped by section), validation, the TOML form of a config
(``--print-config`` / ``--config``) and the generated reference ``docs/configuration.md``.
The field defaults are the *base* configuration; a task's recipe (``gcil_jax/recipes``) sets
what departs from it.  The fields of ``hyper.PER_ROW`` are per-row values of the compiled chunk
(a sweep trains several of them in one program); every other field is static for it, so a run
compiles once.
"""
from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from gcil_jax.methods import ALGOS, METHODS, Method
from gcil_jax.methods import get as get_method

SECTIONS = {
    "task": "the environment",
    "method": "the learning method and its reward",
    "budget": "how much data and how many updates, per cycle and in all",
    "learner": "actor, critic and their optimiser",
    "replay": "replay buffer and hindsight relabeling",
    "demos": "demonstrations",
    "discriminator": "the discriminator (gail, goalgail)",
    "evaluation": "evaluation",
    "run": "seeds, devices and the recipe",
}
TASKS = ("four_rooms", "block_pusher", "fetch_pick_and_place", "fetch_stack_two")  # envs.REGISTRY (a test checks)
PHYSICS = ("auto", "mjx", "mujoco")
PUSHER_DYNAMICS = ("authors", "light")  # envs.block_pusher.DYNAMICS (checked by a test)
DISC_INPUTS = ("sg", "ssg", "sag")
NET_INITS = ("lecun", "glorot", "orthogonal")
AUTO = "auto"  # how an optional field's None is written in TOML and on the command line


def opt(default, section: str, help: str, *, choices=None, lo=None, hi=None, lo_open=False, hi_open=False,
        none: str | None = None, only: str | tuple[str, ...] | None = None):
    """A config field: ``lo``/``hi`` bound numbers (open with ``*_open``); ``none`` names the
    token that stands for a None value; ``only`` names the task(s) the field applies to."""
    only = (only,) if isinstance(only, str) else only
    return dataclasses.field(default=default, metadata=dict(section=section, help=help, choices=choices, lo=lo, hi=hi,
                                                            lo_open=lo_open, hi_open=hi_open, none=none, only=only))


@dataclasses.dataclass(frozen=True)
class Config:
    # ---------------------------------------------------------------- task
    env: str = opt("four_rooms", "task", "task", choices=TASKS)
    walls: str = opt("slide", "task", "four_rooms: slide = a move into a wall keeps its free axis (like the original's "
                     "position servo); refuse = the move is not taken (REFERENCE.md)", choices=("slide", "refuse"),
                     only="four_rooms")
    pusher_dynamics: str = opt("authors", "task", "block_pusher: authors = fitted to the authors' simulation (the block "
                               "creeps ~0.057 per full push); light = agent mass 1, block damping 20 (~0.10 per push)",
                               choices=PUSHER_DYNAMICS, only="block_pusher")
    stack_goal: str = opt("in_place", "task", "fetch_stack_two: in_place = cube 0's goal is its start position and "
                          "cube 1's is stack-height above it (the authors' launcher); random = cube 0's goal is a "
                          "random spot on the table", choices=("in_place", "random"), only="fetch_stack_two")
    stack_height: float = opt(0.025, "task", "fetch_stack_two: cube 1's goal height above cube 0's (the authors' "
                              "0.025; a real stack of 5 cm cubes: 0.05)", lo=0.0, hi=0.2, only="fetch_stack_two")
    arm_collisions: str = opt("auto", "task", "Fetch tasks: on = the arm's meshes collide as in gymnasium-robotics; "
                              "off = only the gripper, fingers, table and cubes; auto = on with C MuJoCo, off on MJX",
                              choices=("auto", "on", "off"), only=("fetch_pick_and_place", "fetch_stack_two"))
    physics: str = opt("auto", "task", "MuJoCo tasks: mjx = MJX on the JAX device; mujoco = C MuJoCo called from the "
                       "jitted loop; auto = mujoco on a CPU, mjx on an accelerator", choices=PHYSICS, only=TASKS[1:])
    # ---------------------------------------------------------------- method
    algo: str = opt("goalgail", "method", "; ".join(f"{m.name}: {m.summary}" for m in METHODS.values()), choices=ALGOS)
    reward_mix: str = opt("paper", "method", "paper: r = (1-delta)*1[success] + delta*log D (Algorithm 1); original: "
                          "r = delta*log D (the authors' logged Four Rooms runs); capped: r = 1[success] + delta*log D "
                          "with critic targets capped at 0 (the authors' Fetch code)",
                          choices=("paper", "original", "capped"))
    delta: float = opt(0.3, "method", "weight of the discriminator reward", lo=0.0, hi=1.0)
    delta_anneal: float = opt(1.0, "method", "factor on delta per delta-anneal-every rollouts (Algorithm 1 anneals "
                              "delta; the authors' code: 0.9 per outer iteration, off in their logged runs); "
                              "1 = constant", lo=0.0, hi=1.0)
    delta_anneal_every: int = opt(250, "method", "rollouts between delta annealing steps (the authors' Four Rooms "
                                  "outer iteration: 250)", lo=1)
    delta_anneal_from: int = opt(0, "method", "rollouts before delta annealing starts (0: from the first)", lo=0)
    train_success: str = opt("threshold", "method", "training success (indicator reward, termination) of a sampled "
                             "transition: threshold = the task's test; exact = only goal == next achieved goal, the "
                             "paper's 1[s' == g] (the authors' HER runs); stored = the flag the episode recorded "
                             "for its own goal, none for a relabeled goal (the authors' GAIL: on Pick & Place gym's "
                             "50-step time limit, on Stack Two none); evaluation always uses the task's test",
                             choices=("threshold", "exact", "stored"))
    expert_replay: bool = opt(False, "method", "expert transitions (relabeled) join every critic and actor-Q batch, as "
                              "Algorithm 1 and the authors' code do; needs expert actions; methods with an "
                              "environment and demos only")
    q_filter: bool = opt(False, "method", "bc_her: apply the BC loss only where Q(s, a_expert) > Q(s, pi(s))")
    bc_beta: float = opt(0.1, "method", "initial BC loss weight for bc_her", lo=0.0)
    bc_anneal: float = opt(0.9, "method", "bc_her: BC weight factor per bc-anneal-every rollouts", lo=0.0, hi=1.0)
    bc_anneal_every: int = opt(250, "method", "bc_her: rollouts between BC weight annealing steps", lo=1)
    # ---------------------------------------------------------------- budget
    total_steps: int = opt(2_400_000, "budget", "training budget in env steps (gradient updates for bc), rounded "
                           "up to whole iterations (the step counters are 32-bit)", lo=1, hi=2_000_000_000)
    n_envs: int = opt(8, "budget", "parallel envs (episodes) per cycle", lo=1)
    updates_per_cycle: int = opt(100, "budget", "policy updates per cycle", lo=1)
    disc_updates_per_cycle: int = opt(50, "budget", "discriminator updates per cycle", lo=0)
    cycles_per_chunk: int = opt(5, "budget", "cycles per compiled chunk", lo=1)
    chunks_per_iter: int = opt(5, "budget", "chunks per iteration; evaluation, logging and checkpoints happen once "
                               "per iteration", lo=1)
    # ---------------------------------------------------------------- learner
    hidden: tuple[int, ...] = opt((128, 128), "learner", "hidden layer sizes of actor and critic (also the "
                                  "discriminator's unless disc-hidden is given)", lo=1)
    actor_lr: float = opt(1e-3, "learner", "actor Adam learning rate", lo=0.0, lo_open=True)
    critic_lr: float = opt(1e-3, "learner", "critic Adam learning rate", lo=0.0, lo_open=True)
    lr_decay: str = opt("linear", "learner", "actor/critic learning rates over the run's updates: constant (none) or "
                        "decayed linearly to lr-final x lr", choices=("none", "linear"))
    lr_final: float = opt(0.0, "learner", "final learning rate as a fraction of the initial one", lo=0.0, hi=1.0)
    net_init: str = opt("lecun", "learner", "actor/critic weight init: lecun (flax's), glorot (TF1's, the authors'), "
                        "orthogonal", choices=NET_INITS)
    polyak: float = opt(0.95, "learner", "target-network averaging weight, applied once per cycle", lo=0.0, hi=1.0)
    gamma: float | None = opt(None, "learner", "discount; auto = the task's (Four Rooms 1 - 1/T, Block Pusher 0.99, "
                              "Fetch 0.98)", lo=0.0, hi=1.0, lo_open=True, hi_open=True, none=AUTO)
    n_step: int = opt(1, "learner", "n-step returns: the critic's target sums the rewards of the next n transitions "
                      "of the sampled one's episode under its goal (stopping at a success or the episode's end) and "
                      "bootstraps from the state after them; 1 = one-step TD (the authors')", lo=1)
    batch_size: int = opt(256, "learner", "agent transitions per update", lo=1)
    expert_batch_size: int = opt(96, "learner", "expert transitions per update (BC term, expert replay)", lo=1)
    random_eps: float = opt(0.3, "learner", "exploration: probability of a uniform random action", lo=0.0, hi=1.0)
    noise_eps: float = opt(0.15, "learner", "exploration: Gaussian action noise std", lo=0.0)
    greedy_envs: int = opt(0, "learner", "how many of each rollout's n_envs episodes run the policy without "
                           "exploration (stored like the others, so the critic sees where the deterministic "
                           "policy comes to rest); below n_envs", lo=0)
    fourier: int = opt(0, "learner", "Fourier features of actor and critic inputs: each normalised observation and "
                       "goal entry x also enters as sin and cos of 2 pi 2^k x / (2 norm-clip) for k < this (0: the "
                       "normalised inputs alone, the authors'); lets the networks vary faster with position (on "
                       "Four Rooms, 7 ends below 0: results/four_rooms_one_seed)", lo=0)
    norm_clip: float = opt(5.0, "learner", "normalised observations and goals are clipped to +-this", lo=0.0,
                           lo_open=True)
    goal_norm: str = opt("achieved", "learner", "what the goal normaliser is fed: achieved = every achieved goal of "
                         "each episode and its goal; desired = each episode's desired goal (the authors' gail and "
                         "goalgail); auto = desired for methods with a discriminator, achieved otherwise",
                         choices=("achieved", "desired", "auto"))
    goal_input: str = opt("absolute", "learner", "what actor and critic see of the goal: absolute = the normalised "
                          "goal (the authors'); relative = also the goal minus the achieved goal, in the goal "
                          "normaliser's scale", choices=("absolute", "relative"))
    # ---------------------------------------------------------------- replay
    buffer_episodes: int = opt(0, "replay", "replay capacity in episodes per seed; 0 = 1e6 transitions' worth", lo=0)
    relabel_p: float = opt(0.8, "replay", "hindsight 'future' relabel probability of agent samples", lo=0.0, hi=1.0)
    full_episodes: bool = opt(False, "replay", "keep all T steps of every agent episode and built-in demo instead of "
                              "ending it at its first success (the authors' Fetch runs)")
    sample_window: int = opt(0, "replay", "sample only the first W steps of every agent episode and demo (0: all; "
                             "the authors' Pick & Place GAIL and goalGAIL runs: 50; none on Stack Two)", lo=0)
    # ---------------------------------------------------------------- demos
    demos: str | None = opt(None, "demos", "demonstration .npz (gcil-jax demos); builtin = n-demos episodes of the "
                            "built-in scripted expert, generated on the fly", none="builtin")
    n_demos: int = opt(20, "demos", "number of built-in demos", lo=1)
    demo_seed: int = opt(0, "demos", "goal-sampling seed of the built-in demos (see demo-seeding)",
                         lo=0, hi=2**30)
    demo_seeding: str = opt("per_seed", "demos", "built-in demos: per_seed = training seed s gets its own set, drawn "
                            "with seed demo-seed + s (the authors drew fresh demos in every run); shared = one set, "
                            "drawn with demo-seed, for every seed", choices=("per_seed", "shared"))
    demo_eps: float = opt(0.0, "demos", "built-in demos from a sub-optimal expert: probability of a uniform random "
                          "action", lo=0.0, hi=1.0)
    demo_sigma: float = opt(0.0, "demos", "built-in demos from a sub-optimal expert: Gaussian action noise std", lo=0.0)
    expert_relabel: bool = opt(True, "demos", "relabel expert goals with later states of the same demo")
    expert_relabel_p: float = opt(1.0, "demos", "probability that an expert sample's goal is relabeled (1: every one, "
                                  "Algorithm 1; the authors' code: 0.8)", lo=0.0, hi=1.0)
    # ---------------------------------------------------------------- discriminator
    disc_input: str = opt("ssg", "discriminator", "sg = (s, g), ssg = (s, s', g), sag = (s, a, g); sg and ssg need "
                          "no expert actions", choices=DISC_INPUTS)
    disc_hidden: tuple[int, ...] = opt((128, 128), "discriminator", "hidden layer sizes of the discriminator", lo=1)
    disc_init: str = opt("lecun", "discriminator", "weight init: lecun (flax's), orthogonal (gain 1, the authors'), "
                         "glorot", choices=NET_INITS)
    disc_lr: float = opt(1e-3, "discriminator", "discriminator Adam learning rate", lo=0.0, lo_open=True)
    disc_lr_decay: bool = opt(False, "discriminator", "the discriminator's learning rate follows lr-decay too (over "
                              "its own updates); off = constant")
    disc_batch_size: int = opt(256, "discriminator", "agent and expert samples per discriminator update, each", lo=1)
    disc_relabel_p: float | None = opt(0.0, "discriminator", "hindsight relabel probability of the agent samples D "
                                       "trains on (0: none, the authors' code); auto = the policy's (relabel-p, 0 "
                                       "for gail)", lo=0.0, hi=1.0, none=AUTO)
    gp_weight: float = opt(10.0, "discriminator", "gradient-penalty weight, 0 = off", lo=0.0)
    # ---------------------------------------------------------------- evaluation
    eval_noise: float = opt(0.0, "evaluation", "Gaussian action noise std during evaluation (0: deterministic; "
                            "the authors' protocol: 0.15)", lo=0.0, hi=1.0)
    # ---------------------------------------------------------------- run
    seed: int = opt(0, "run", "first seed; seeds are seed, seed+1, ...", lo=0, hi=2**30)
    seeds: int = opt(1, "run", "independent seeds trained at once in one vmapped program", lo=1)
    devices: int = opt(0, "run", "at most this many devices the seeds are split over (one per CPU core), the fewest "
                       "giving each the smallest share; a count that does not divide seeds repeats the last seed; "
                       "0 = all of this machine's. A resource setting: resume may change it", lo=0)
    recipe: str = opt("tuned", "run", "the task's recipe this config was resolved from (gcil_jax/recipes/TASK.toml)")
    recipe_version: int = opt(6, "run", "version of that recipe file", lo=0)

    # ---------------------------------------------------------------- derived switches
    @property
    def method(self) -> Method:
        return get_method(self.algo)  # ValueError naming the choices for an unknown name

    @property
    def uses_env(self) -> bool:
        return self.method.uses_env

    @property
    def uses_demos(self) -> bool:
        return self.method.uses_demos

    @property
    def uses_bc(self) -> bool:
        return self.method.bc_loss

    @property
    def uses_disc(self) -> bool:
        return self.method.disc_reward

    @property
    def needs_actions(self) -> bool:
        """Whether expert actions are read anywhere (BC losses, an (s,a,g) discriminator, or
        expert transitions in the critic's batch)."""
        return self.uses_bc or (self.uses_disc and self.disc_input == "sag") or self.expert_replay_on

    @property
    def expert_replay_on(self) -> bool:
        """Whether expert transitions join the critic/actor batch."""
        return self.expert_replay and self.method.expert_replay_allowed

    @property
    def goal_norm_desired(self) -> bool:
        """Whether the goal normaliser is fed desired goals only (``goal_norm`` resolved)."""
        return self.goal_norm == "desired" or (self.goal_norm == "auto" and self.uses_disc)

    # ---------------------------------------------------------------- serialisation
    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Config":
        """A config from a (possibly partial) dict of fields; old run directories' config.json
        files go through :func:`upgrade` first."""
        if not isinstance(d, dict):
            raise ValueError(f"a config must be a JSON object of fields, got {type(d).__name__}")
        d = upgrade(d)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown config keys: {', '.join(sorted(unknown))}")
        return cls(**{k: coerce(k, v) for k, v in d.items()})._check_types()

    def _check_types(self) -> "Config":
        """Each field has its default's type (a saved or hand-written config may not); every
        number is finite."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.metadata["none"] is not None:
                continue
            kind = field_kind(f)
            if kind == "bool":
                ok, what = isinstance(v, bool), "true or false"
            elif kind == "int":
                ok, what = isinstance(v, int) and not isinstance(v, bool), "an integer"
            elif kind == "sizes":
                ok = isinstance(v, tuple) and all(isinstance(h, int) and not isinstance(h, bool) for h in v)
                what = "a list of integers"
            elif kind == "str":
                ok, what = isinstance(v, str), "a string"
            else:
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                what = "a finite number"
            if not ok:
                raise ValueError(f"{flag_name(f.name)} must be {what}, got {v!r}")
        return self

    def validate(self) -> "Config":
        """Types, choices and ranges from the field metadata, then the checks across fields."""
        self._check_types()
        for f in dataclasses.fields(self):
            check_value(f, getattr(self, f.name))
        if self.greedy_envs and self.greedy_envs >= self.n_envs:
            raise ValueError(f"--greedy-envs must be below --n-envs ({self.n_envs}), so that one env explores; "
                             f"got {self.greedy_envs} (--greedy-envs 0: every env explores)")
        return self


def field_kind(f: dataclasses.Field) -> str:
    d = f.default
    if isinstance(d, bool):
        return "bool"
    if isinstance(d, int):
        return "int"
    if isinstance(d, tuple):
        return "sizes"
    if isinstance(d, str) or f.metadata["none"] == "builtin":
        return "str"
    return "float"


FIELDS: dict[str, dataclasses.Field] = {f.name: f for f in dataclasses.fields(Config)}


def flag_name(name: str) -> str:
    return name.replace("_", "-")


def range_text(m: dict) -> str | None:
    lo, hi = m["lo"], m["hi"]
    g = lambda x: str(x) if isinstance(x, int) else f"{x:g}"  # noqa: E731  (integers in full)
    if lo is not None and hi is not None:
        return f"in {'(' if m['lo_open'] else '['}{g(lo)}, {g(hi)}{')' if m['hi_open'] else ']'}"
    if lo is not None:
        return f"{'>' if m['lo_open'] else '>='} {g(lo)}"
    return None


def check_value(f: dataclasses.Field, v) -> None:
    """``ValueError`` naming the flag when ``v`` is outside field ``f``'s choices or range."""
    m = f.metadata
    if v is None:
        return
    if m["choices"] is not None and v not in m["choices"]:
        raise ValueError(f"unknown {flag_name(f.name)} {v!r}; choose from {', '.join(m['choices'])}")
    if isinstance(v, tuple) and not v:
        raise ValueError(f"{flag_name(f.name)} must list at least one size, got an empty list")
    values = v if isinstance(v, tuple) else (v,) if isinstance(v, (int, float)) and not isinstance(v, bool) else ()
    for x in values:
        bad = ((m["lo"] is not None and (x <= m["lo"] if m["lo_open"] else x < m["lo"]))
               or (m["hi"] is not None and (x >= m["hi"] if m["hi_open"] else x > m["hi"])))
        if bad:
            raise ValueError(f"{flag_name(f.name)} must be {range_text(m)}, got {v!r}")


def parse_value(f: dataclasses.Field, s: str, sizes_sep: str = ","):
    """Field ``f``'s value from a command-line token (its none token, on/off words, sizes as
    ``256,256``), checked against its choices and range; ``ValueError`` otherwise."""
    kind, none = field_kind(f), f.metadata["none"]
    if none is not None and s == none:
        return None
    words = {"true": True, "yes": True, "1": True, "false": False, "no": False, "0": False}
    try:
        if kind == "bool":
            v = words[s.lower()]
        else:
            v = {"int": int, "float": float, "str": str,
                 "sizes": lambda x: tuple(int(h) for h in x.split(sizes_sep))}[kind](s)
    except (ValueError, KeyError):
        want = {"bool": "true or false", "int": "an integer", "float": "a number",
                "sizes": f"sizes like 256{sizes_sep}256"}[kind]
        raise ValueError(f"expected {want}{' or ' + none if none else ''}, got {s!r}") from None
    check_value(f, v)
    return v


def coerce(name: str, v):
    """A JSON/TOML value into the field's Python form (lists -> tuples, the none token -> None)."""
    f = FIELDS.get(name)
    if f is None:
        return v
    if f.metadata["none"] is not None and v == f.metadata["none"]:
        return None
    if field_kind(f) == "sizes" and isinstance(v, list):
        return tuple(v)
    if field_kind(f) == "float" and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


# ---------------------------------------------------------------- old run directories
# Fields added after runs were first saved, with the value those older runs used.
ADDED: dict[str, Any] = {"lr_decay": "none", "lr_final": 0.0, "disc_relabel_p": None, "expert_replay": False,
                         "train_success": "threshold", "net_init": "lecun", "disc_init": "lecun",
                         "goal_norm": "achieved", "full_episodes": False, "pusher_dynamics": "light",
                         "sample_window": 0, "demo_seeding": "shared", "stack_goal": "random", "stack_height": 0.05,
                         "arm_collisions": "auto", "delta_anneal": 1.0, "delta_anneal_every": 250, "delta_anneal_from": 0,
                         "disc_lr_decay": False}
# Options that were removed, with the value at which they had no effect.
REMOVED: dict[str, Any] = {"twin_q": False, "target_noise": 0.0, "action_l2": 0.0, "disc_norm": False,
                           "polyak_per_update": False}
# The old ``schedule`` presets as recipes: (task, schedule) -> recipe; schedules not listed keep their name.
SCHEDULE_AS_RECIPE = {("fetch_pick_and_place", "paper"): "tuned"}


class RemovedOptionError(ValueError):
    """An old run used an option this version no longer has; its logs load, its checkpoints do not."""


def upgrade(d: dict[str, Any], *, strict: bool = False) -> dict[str, Any]:
    """An old config.json dict in today's fields: fields added since get the value the old run
    used; removed options are dropped where they were off (with ``strict``, a removed option
    that was on raises :class:`RemovedOptionError`: such a run cannot be rebuilt); ``schedule``
    becomes ``recipe`` (version 0: the preset before recipe files)."""
    d = dict(d)
    if "schedule" in d:
        sched = d.pop("schedule")
        env = d.get("env", "four_rooms")
        d.setdefault("recipe", SCHEDULE_AS_RECIPE.get((env, sched), sched))
        d.setdefault("recipe_version", 0)
    on = {k: d[k] for k in REMOVED if k in d and d[k] != REMOVED[k]}
    if d.get("lr_decay") == "cosine":
        on["lr_decay"] = "cosine"
    if strict and str(d.get("env", "")).startswith("fetch_") and "arm_collisions" not in d:
        raise RemovedOptionError("this run trained on the earlier Fetch model (a reduced end effector, before "
                                 "2026-12-17), which gcil-jax no longer has: its logs can be read and plotted, it "
                                 "cannot be resumed or evaluated")
    if on and strict:
        raise RemovedOptionError("this run used options that gcil-jax no longer has ("
                                 + ", ".join(f"{flag_name(k)} {v}" for k, v in on.items())
                                 + "): its logs can be read and plotted, it cannot be resumed or evaluated")
    for k in REMOVED:
        d.pop(k, None)
    if "lr_decay" in on:
        d["lr_decay"] = "linear"  # readable; strict loading refused it above
    env = d.get("env", FIELDS["env"].default)
    only = lambda k: FIELDS[k].metadata["only"]  # noqa: E731  (another task's option keeps the default)
    added = {k: v if not only(k) or env in only(k) else FIELDS[k].default for k, v in ADDED.items()}
    return {**{k: v for k, v in added.items() if k not in d}, **d}


def make_env(cfg: "Config"):
    """The task ``cfg`` names, with the options that apply to it."""
    from gcil_jax.envs import make

    kw = {}
    for f in dataclasses.fields(cfg):
        if f.metadata["only"] and cfg.env in f.metadata["only"]:
            kw[{"pusher_dynamics": "dynamics"}.get(f.name, f.name)] = getattr(cfg, f.name)
    if "physics" in kw:
        kw["physics"] = None if cfg.physics == "auto" else cfg.physics
    if "arm_collisions" in kw:
        kw["arm_collisions"] = {"auto": None, "on": True, "off": False}[cfg.arm_collisions]
    return make(cfg.env, **kw)


def foreign_options(env: str, layer: dict[str, Any], changed_only: bool = False) -> list[str]:
    """The fields of ``layer`` that are options of other tasks than ``env`` (with
    ``changed_only``, only those set away from their base default: a full config file lists
    every field)."""
    out = []
    for k, v in layer.items():
        only = FIELDS[k].metadata["only"] if k in FIELDS else None
        if only and env not in only and not (changed_only and coerce(k, v) == FIELDS[k].default):
            out.append(f"--{flag_name(k)} is an option of {', '.join(only)}, not of {env}")
    return out
