"""Command line: ``gcil-jax train | eval | demos | plot | bench | experiment``."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from gcil_jax.config import (ALGOS, DISC_INPUTS, GOAL_NORMS, LR_DECAYS, NET_INITS, PHYSICS, PUSHER_DYNAMICS,
                             REWARD_MIXES, SCHEDULES, TRAIN_SUCCESS, Config, schedule_preset, with_schedule)

# the paper's sub-optimal experts (eps, sigma) per task (section 5.3)


def _int_at_least(lo: int):
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v
    return parse


_positive_int = _int_at_least(1)


def _prob(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {v}")
    return v


def _nonneg(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _hidden(s: str) -> tuple[int, ...]:
    try:
        v = tuple(int(x) for x in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated sizes like 256,256, got {s!r}") from None
    if not v or min(v) < 1:
        raise argparse.ArgumentTypeError(f"layer sizes must be >= 1, got {s!r}")
    return v


def _env_names():
    from envs import REGISTRY

    return sorted(REGISTRY)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcil-jax", description=__doc__.split("\n")[0] + " Goal-conditioned imitation learning in JAX.")
    from gcil_jax import __version__

    p.add_argument("--version", action="version", version=f"gcil-jax {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{train,eval,demos,plot,bench,experiment}")

    t = sub.add_parser("train", help="train a goal-conditioned policy", description=(
        "Train with one fused, jitted program per chunk (rollouts, replay, hindsight, updates), "
        "vmapped over seeds. Writes config.json, metrics.csv/.jsonl, coverage.png and checkpoints "
        "into --out. Ctrl-C saves a checkpoint; continue with --resume DIR."))
    d = Config()
    t.add_argument("--env", choices=_env_names(), default=None, help=f"task (default {d.env})")
    t.add_argument("--physics", choices=PHYSICS, default=None,
                   help="MuJoCo tasks: mjx = MJX on the JAX device; mujoco = C MuJoCo (multi-threaded) called "
                        "from the jitted loop; auto = mujoco on a CPU, mjx on an accelerator (default auto)")
    t.add_argument("--walls", choices=("refuse", "slide"), default=None,
                   help="four_rooms: refuse = a move into a wall is not taken (REFERENCE.md); slide = the free axis "
                        f"of the move is kept, like the original's position servo against a wall (default {d.walls})")
    t.add_argument("--pusher-dynamics", choices=PUSHER_DYNAMICS, default=None,
                   help="block_pusher: authors = fitted to the authors' simulation (the agent reaches its target, "
                        "the block creeps ~0.057 per full push); light = agent mass 1, block damping 20 (a full "
                        f"push moves the block ~0.10 per step; runs before session 11) (default {d.pusher_dynamics})")
    t.add_argument("--algo", choices=ALGOS, default=None,
                   help="goalgail: GAIL + HER (Algorithm 1); gail: goal-conditioned GAIL, no hindsight on agent data; "
                        "her: DDPG+HER, no demos; bc: goal-conditioned behaviour cloning on the demos, no env; "
                        f"bc_her: DDPG+HER plus an annealed BC loss (default {d.algo})")
    t.add_argument("--seeds", type=_positive_int, default=None, help="independent seeds trained at once in one vmapped program, split over --devices (default 1)")
    t.add_argument("--seed", type=int, default=None, help="first seed; seeds are seed, seed+1, ... (default 0)")
    t.add_argument("--devices", type=int, default=None,
                   help="at most this many devices the seeds are split over (on a CPU one device per core; at most --seeds): "
                        "the fewest that give each the smallest share (--seeds 4 --devices 3 runs 2 + 2 on 2); when they "
                        "do not divide --seeds the last seed is repeated to fill the last device; 0: all of this "
                        "machine's (default 0)")
    t.add_argument("--demos", default=None, metavar="FILE",
                   help="demonstration .npz (gcil-jax demos); default: --n-demos built-in expert demos generated on the fly")
    t.add_argument("--n-demos", type=_positive_int, default=None, help=f"number of built-in demos (default {d.n_demos})")
    t.add_argument("--total-steps", type=_positive_int, default=None,
                   help=f"training budget in env steps, rounded up to whole iterations; gradient updates for --algo bc (default {d.total_steps})")
    t.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/ENV_ALGO_TIME)")
    t.add_argument("--overwrite", action="store_true",
                   help="start afresh in an --out that holds another run, deleting its checkpoints and metrics "
                        "(without it such an --out is refused)")
    t.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR from its last checkpoint (other flags but --total-steps and --devices are taken from DIR/config.json)")
    t.add_argument("--schedule", choices=sorted(SCHEDULES), default=None,
                   help="paper: the authors' schedule and sizes (1 env x 300 steps + 200 updates + 100 discriminator "
                        "updates per cycle (40 + 20 on Fetch), 250 cycles = 75k Four Rooms steps per iteration, 2x256 networks, Adam 1e-4, delta 0.1, "
                        "Glorot actor/critic and orthogonal D init, goal stats from desired goals for gail/goalgail, "
                        "reward-mix original); "
                        "fast: 8 envs + 100 + 50 updates per cycle, 25 cycles = 60k steps per iteration, 2x64 networks, "
                        "Adam 1e-3, delta 0.3, constant learning rates (the benchmarks' and figures' preset); "
                        "tuned: fast with 2x128 networks, the actor/critic learning rates decayed linearly to 0 "
                        "over --total-steps and D's agent samples not hindsight-relabeled (default tuned)")
    t.add_argument("--n-envs", type=_positive_int, default=None, help="parallel envs (episodes) per cycle (overrides the schedule)")
    t.add_argument("--updates-per-cycle", type=_positive_int, default=None, help="gradient updates per cycle (overrides the schedule)")
    t.add_argument("--cycles-per-chunk", type=_positive_int, default=None, help="cycles per compiled chunk (overrides the schedule)")
    t.add_argument("--chunks-per-iter", type=_positive_int, default=None, help="chunks per iteration; evaluation, logging and checkpoints happen once per iteration")
    t.add_argument("--hidden", type=_hidden, default=None, help="hidden layer sizes of actor and critic (default 128,128; fast 64,64; paper 256,256)")
    t.add_argument("--batch-size", type=_positive_int, default=None, help=f"agent transitions per update (default {d.batch_size})")
    t.add_argument("--expert-batch-size", type=_positive_int, default=None, help=f"expert transitions per update (default {d.expert_batch_size})")
    t.add_argument("--actor-lr", type=_nonneg, default=None, help=f"actor Adam learning rate (default {d.actor_lr})")
    t.add_argument("--critic-lr", type=_nonneg, default=None, help=f"critic Adam learning rate (default {d.critic_lr})")
    t.add_argument("--lr-decay", choices=LR_DECAYS, default=None,
                   help=f"decay the actor and critic learning rates over the run's updates to lr-final x lr (default {d.lr_decay}; none with --schedule fast or paper)")
    t.add_argument("--lr-final", type=_prob, default=None, help=f"final learning rate as a fraction of the initial (default {d.lr_final})")
    t.add_argument("--polyak", type=_prob, default=None, help="target-network averaging weight (default 0.95)")
    t.add_argument("--gamma", type=_prob, default=None,
                   help="discount (default: the task's, 1 - 1/T on Four Rooms, 0.99 Block Pusher, 0.98 Fetch; "
                        "the authors' Fetch runs used 0.99)")
    t.add_argument("--net-init", choices=NET_INITS, default=None,
                   help=f"actor/critic weight init: lecun (flax's default), glorot (TF1's default, the authors' code), "
                        f"orthogonal (default {d.net_init})")
    t.add_argument("--goal-norm", choices=GOAL_NORMS, default=None,
                   help="what the goal normaliser is fed: achieved = every achieved goal of each episode and its goal; "
                        "desired = each episode's desired goal (the authors' gail and goalgail); auto = desired for "
                        f"gail/goalgail, achieved otherwise (default {d.goal_norm})")
    t.add_argument("--action-l2", type=_nonneg, default=None,
                   help=f"weight of the actor's action penalty mean(pi^2) (default {d.action_l2}; OpenAI baselines' HER uses 1.0)")
    t.add_argument("--polyak-per-update", action=argparse.BooleanOptionalAction, default=None,
                   help="average the targets after every update instead of once per cycle")
    t.add_argument("--twin-q", action=argparse.BooleanOptionalAction, default=None,
                   help="two critics, the smaller one's value as the TD target (TD3's clipped double Q; not the paper's)")
    t.add_argument("--target-noise", type=_nonneg, default=None,
                   help=f"std of clipped Gaussian noise on the target action (TD3's target smoothing, 0.2 there; default {d.target_noise})")
    t.add_argument("--buffer-episodes", type=_positive_int, default=None,
                   help="replay capacity in episodes per seed (default: 1e6 transitions' worth)")
    t.add_argument("--relabel-p", type=_prob, default=None, help=f"hindsight 'future' relabel probability (default {d.relabel_p})")
    t.add_argument("--no-expert-relabel", action="store_true", help="do not relabel expert goals with later states of the same demo")
    t.add_argument("--expert-relabel-p", type=_prob, default=None,
                   help=f"probability that an expert sample's goal is relabeled (default {d.expert_relabel_p}: every one, "
                        "Algorithm 1; the authors' code: 0.8, their 'future' strategy with replay_k 4)")
    t.add_argument("--expert-replay", action=argparse.BooleanOptionalAction, default=None,
                   help="put expert-batch-size expert transitions (relabeled) into every critic and actor-Q batch, "
                        "as Algorithm 1 and the authors' code do for bc_her, gail and goalgail; needs expert actions "
                        f"(default {'on' if d.expert_replay else 'off'})")
    t.add_argument("--full-episodes", action=argparse.BooleanOptionalAction, default=None,
                   help="keep all T steps of every agent episode and built-in demo instead of ending it at its first "
                        "success (the authors' Fetch runs: their episodes ended only at gym's TimeLimit, so their "
                        "demos go on holding the cube at the goal); a --demos file's lengths are used as given "
                        "(default off)")
    t.add_argument("--sample-window", type=_int_at_least(0), default=None, metavar="W",
                   help="sample only the first W steps of every agent episode and demo (0: no cap). The authors' "
                        "Fetch runs saw steps 0-49 of each 100-step rollout (gym's 50-step TimeLimit ended their "
                        "sampling window): --full-episodes --sample-window 50 (default 0)")
    t.add_argument("--q-filter", action="store_true", help="apply the BC loss only where Q(s, a_expert) > Q(s, pi(s)) (bc_her)")
    t.add_argument("--bc-beta", type=_nonneg, default=None, help=f"initial BC loss weight for bc_her, x{d.bc_anneal} per {d.bc_anneal_every} rollouts (default {d.bc_beta})")
    t.add_argument("--disc-input", choices=DISC_INPUTS, default=None,
                   help=f"discriminator input: sg = (s,g), ssg = (s,s',g), sag = (s,a,g); sg and ssg need no expert actions (default {d.disc_input})")
    t.add_argument("--reward-mix", choices=REWARD_MIXES, default=None,
                   help="original: r = delta*log D (the authors' logged Four Rooms runs); "
                        "paper: r = (1-delta)*1[success] + delta*log D (Algorithm 1); "
                        "capped: r = 1[success] + delta*log D with critic targets capped at 0, so a success's target is 0 "
                        "whatever D says (the authors' Fetch code) "
                        f"(default {d.reward_mix}; --schedule paper: original)")
    t.add_argument("--train-success", choices=TRAIN_SUCCESS, default=None,
                   help="training success (indicator reward and termination) of a sampled transition: threshold = "
                        "the task's test; exact = only goal == next achieved goal, the paper's 1[s_{t+1} == g] and "
                        f"the authors' Block Pusher code (default {d.train_success}; evaluation always uses the task's test)")
    t.add_argument("--delta", type=_nonneg, default=None, help=f"weight of the discriminator reward (default {d.delta})")
    t.add_argument("--delta-anneal", type=_prob, default=None, help="multiply delta by this each iteration (default 1: no annealing)")
    t.add_argument("--disc-updates-per-cycle", type=int, default=None, help="discriminator updates per cycle (paper: 100 per 200 policy updates; overrides the schedule)")
    t.add_argument("--disc-relabel-p", type=_prob, default=None,
                   help="hindsight relabeling probability of the agent samples the discriminator trains on "
                        "(default 0, as in the authors' code; --schedule fast: the policy's, --relabel-p for goalgail "
                        "and 0 for gail)")
    t.add_argument("--disc-hidden", type=_hidden, default=None, help="hidden layer sizes of the discriminator (default: as --hidden)")
    t.add_argument("--disc-lr", type=_nonneg, default=None, help=f"discriminator Adam learning rate (default {d.disc_lr})")
    t.add_argument("--disc-init", choices=NET_INITS, default=None,
                   help=f"discriminator weight init: lecun (flax's default), orthogonal (gain 1, the authors' D), glorot "
                        f"(default {d.disc_init})")
    t.add_argument("--gp-weight", type=_nonneg, default=None, help=f"gradient-penalty weight, 0 = off (default {d.gp_weight}; the paper schedule uses 0 on Pick & Place)")
    t.add_argument("--disc-norm", action=argparse.BooleanOptionalAction, default=None,
                   help="feed the discriminator normalised states and goals (the authors' saw raw inputs)")
    t.add_argument("--demo-eps", type=_prob, default=None, help="built-in demos from a sub-optimal expert: probability of a uniform random action")
    t.add_argument("--demo-sigma", type=_nonneg, default=None, help="built-in demos from a sub-optimal expert: Gaussian action noise std")
    t.add_argument("--eval-noise", type=_nonneg, default=None, help="Gaussian action noise during evaluation (0.15 = the original protocol; default 0: deterministic)")
    t.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events to DIR/tb")
    t.add_argument("--no-progress", action="store_true", help="no progress bar: one flushed line per evaluation instead (for logs and nohup)")

    e = sub.add_parser("eval", help="evaluate a run's latest checkpoint (coverage)")
    e.add_argument("run_dir", metavar="RUN_DIR")
    e.add_argument("--eval-noise", type=_nonneg, default=None, help="override the run's evaluation noise")

    m = sub.add_parser("demos", help="write scripted-expert demonstrations to a .npz file")
    m.add_argument("--env", choices=_env_names(), default="four_rooms", help="task (default four_rooms)")
    m.add_argument("--walls", choices=("refuse", "slide"), default=None,
                   help=f"four_rooms: the wall model (as for train; default {Config().walls})")
    m.add_argument("--pusher-dynamics", choices=PUSHER_DYNAMICS, default=None,
                   help=f"block_pusher: authors or light (as for train; default {Config().pusher_dynamics})")
    m.add_argument("--n", type=_positive_int, default=20, help="number of demonstrations (default 20)")
    m.add_argument("--out", default="demos.npz", help="output file (default demos.npz)")
    m.add_argument("--seed", type=int, default=0, help="goal-sampling seed (default 0)")
    m.add_argument("--state-only", action="store_true", help="omit the actions")
    m.add_argument("--eps", type=_prob, default=None, help="sub-optimal expert: probability of a uniform random action")
    m.add_argument("--sigma", type=_nonneg, default=None, help="sub-optimal expert: std of Gaussian noise added to the expert action")
    m.add_argument("--suboptimal", action="store_true",
                   help="use the paper's (eps, sigma) for the task: four_rooms (0.4, 1.5), block_pusher (0.5, 0.3), "
                        "fetch_pick_and_place (0.4, 0.2), fetch_stack_two (0.1, 0)")

    b = sub.add_parser("bench", help="throughput of the fused chunk (compile time, updates/s, env steps/s, FLOP/s, memory, scaling)",
                       description="Times the fused chunk per method and seed count: compile time, updates/s, env steps/s, "
                                   "achieved FLOP/s (XLA cost analysis) as a fraction of this machine's measured matmul rate at "
                                   "the same layer size, memory; then the scaling curve over parallel envs. Medians of --repeats "
                                   "timed calls after a warm-up. Or, with --env-steps, the environments alone.")
    b.add_argument("--env", default="four_rooms", help="task (default four_rooms)")
    b.add_argument("--algo", default="goalgail,her", help="comma-separated methods (default goalgail,her)")
    b.add_argument("--seeds", default="1,5,10", help="comma-separated seed counts (default 1,5,10)")
    b.add_argument("--schedule", choices=sorted(SCHEDULES), default="fast",
                   help="schedule preset (default fast: 2x64, the figures' preset; tuned: the training default, 2x128; paper: 2x256, 1 env, 200 + 100 updates per cycle)")
    b.add_argument("--cycles", type=_positive_int, default=2, help="cycles per timed chunk (default 2)")
    b.add_argument("--repeats", type=_positive_int, default=3, help="timed repeats after warm-up; the median is reported (default 3)")
    b.add_argument("--scale-envs", default="1,4,16,64,256,1024,4096",
                   help="parallel-env counts for the scaling curve of the first method; '' to skip (default 1,4,16,64,256,1024,4096)")
    b.add_argument("--devices", type=int, default=0,
                   help="devices each seed count is split over, as train --devices (default 0: automatic)")
    b.add_argument("--no-flops", action="store_true", help="skip the FLOP count and the matmul-peak measurement")
    b.add_argument("--out", default=None, help="also write the rows to this JSON file and a Markdown table next to it")
    b.add_argument("--env-steps", action="store_true",
                   help="measure the environments alone instead: env steps/s of --n-envs parallel episodes per "
                        "task (--env, comma-separated or 'all') and --physics backend")
    b.add_argument("--physics", default="mujoco,mjx", help="with --env-steps: backends (default mujoco,mjx)")
    b.add_argument("--n-envs", default="1,64,512", help="with --env-steps: parallel envs (default 1,64,512)")

    x = sub.add_parser("experiment", help="reproduce one of the paper's figures (python -m experiments.figures)",
                       add_help=False)
    x.add_argument("args", nargs=argparse.REMAINDER, help="NAME [--env E] [--quick] ...; see gcil-jax experiment --help")

    pl = sub.add_parser("plot", help="figures from a run directory")
    pl.add_argument("what", choices=("coverage", "disc", "curve"),
                    help="coverage: evaluation cells reached / not reached (Figure 2); disc: D(s, g) over the map "
                         "for one goal (Figure 6); curve: coverage against env steps")
    pl.add_argument("run_dir", metavar="RUN_DIR")
    pl.add_argument("--goal", type=_point, default=None, help="goal x,y for the discriminator map (default: a far corner)")
    pl.add_argument("--seed-index", type=int, default=0, help="which seed of the run to draw (default 0)")
    pl.add_argument("--out", default=None, help="output PNG (default RUN_DIR/coverage_map.png, disc_map.png or coverage.png)")
    return p


def _point(s: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y, got {s!r}") from None
    return (x, y)


def _train_config(a: argparse.Namespace) -> Config:
    base = Config() if a.env is None else Config(env=a.env)
    if a.schedule is not None:
        base = with_schedule(base, a.schedule)
    over = {}
    for f in dataclasses.fields(Config):
        v = getattr(a, f.name, None)
        if v is not None and f.name != "schedule":
            over[f.name] = v
    if a.no_expert_relabel:
        over["expert_relabel"] = False
    if a.q_filter:
        over["q_filter"] = True
    if a.hidden is not None and a.disc_hidden is None:
        over["disc_hidden"] = a.hidden
    if a.disc_updates_per_cycle is not None and a.disc_updates_per_cycle < 0:
        raise ValueError("--disc-updates-per-cycle must be >= 0")
    cfg = dataclasses.replace(base, **over)
    if cfg.schedule in SCHEDULES and any(getattr(cfg, k) != v for k, v in schedule_preset(cfg.schedule, cfg.env).items()):
        cfg = dataclasses.replace(cfg, schedule="custom")
    if cfg.demos and not cfg.uses_demos:
        raise ValueError(f"--algo {cfg.algo} learns without demonstrations: drop --demos (or pick "
                         "goalgail, gail, bc or bc_her)")
    return cfg.validate()


def cmd_train(a) -> int:
    from gcil_jax.driver import load_run_config, run

    if a.resume:
        if not os.path.exists(os.path.join(a.resume, "config.json")):
            raise ValueError(f"cannot resume: {a.resume!r} has no config.json")
        cfg = load_run_config(a.resume)
        if a.total_steps is not None and a.total_steps != cfg.total_steps:
            if cfg.lr_decay != "none":
                print(f"note: --lr-decay {cfg.lr_decay} spans --total-steps; the learning rates from here on follow "
                      f"the schedule for {a.total_steps:,} env steps, not {cfg.total_steps:,}", file=sys.stderr)
            cfg = dataclasses.replace(cfg, total_steps=a.total_steps)
        if a.devices is not None:  # a resource setting: the run may continue on another machine
            cfg = dataclasses.replace(cfg, devices=a.devices)
        out = a.resume
    else:
        cfg = _train_config(a)
        out = a.out or os.path.join("runs", f"{cfg.env}_{cfg.algo}_{time.strftime('%Y%m%d-%H%M%S')}")
    print(f"run directory: {out}")
    res = run(cfg, out, resume=bool(a.resume), tensorboard=a.tensorboard, progress=not a.no_progress,
              overwrite=a.overwrite)
    if res.rows and not a.no_progress:  # with --no-progress the driver printed a line per evaluation
        last = res.rows[-1]
        print(f"iteration {last['iteration']}: {last['env_steps']:,} env steps, {last['updates']:,} updates, "
              f"coverage {last['coverage']:.3f}")
    return 130 if res.status == "interrupted" else 0


def cmd_eval(a) -> int:
    from gcil_jax.driver import evaluate_run

    print(json.dumps(evaluate_run(a.run_dir, a.eval_noise), indent=2))
    return 0


def cmd_demos(a) -> int:
    import envs
    from gcil_jax import demos as dm

    if a.walls is not None and a.env != "four_rooms":
        raise ValueError(f"--walls is a four_rooms option, not one of {a.env}")
    if a.pusher_dynamics is not None and a.env != "block_pusher":
        raise ValueError(f"--pusher-dynamics is a block_pusher option, not one of {a.env}")
    env = envs.make(a.env, **({"dynamics": a.pusher_dynamics or Config().pusher_dynamics} if a.env == "block_pusher" else
                              {"walls": a.walls or Config().walls} if a.env == "four_rooms" else {}))
    e, sig = dm.SUBOPTIMAL.get(a.env, (0.0, 0.0)) if a.suboptimal else (0.0, 0.0)
    e = a.eps if a.eps is not None else e
    sig = a.sigma if a.sigma is not None else sig
    eps = dm.generate(env, a.n, seed=a.seed, eps=e, sigma=sig)
    dm.save(a.out, env, eps, include_actions=not a.state_only)
    import numpy as np

    succ = np.asarray(env.is_success(eps.ag[np.arange(a.n), eps.length], eps.goal)).mean()
    noise = f", eps {e}, sigma {sig}" if (e or sig) else ""
    print(f"wrote {a.n} {a.env} demonstrations to {a.out} (mean length {float(np.mean(eps.length)):.1f}, "
          f"success {succ:.2f}{noise})")
    return 0


def _int_list(s: str, flag: str) -> list[int]:
    try:
        v = [int(x) for x in s.split(",") if x]
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated integers, got {s!r}") from None
    if not v:
        raise ValueError(f"{flag} must list at least one integer, got {s!r}")
    if min(v) < 1:
        raise ValueError(f"{flag} must be >= 1, got {s!r}")
    return v


def cmd_bench(a) -> int:
    from gcil_jax import bench

    if a.out and os.path.splitext(a.out)[1].lower() == ".md":
        raise ValueError(f"--out {a.out!r}: give the JSON file (e.g. {os.path.splitext(a.out)[0]}.json); "
                         "its Markdown twin is written beside it")
    names = _env_names() if a.env == "all" else [x for x in a.env.split(",") if x]
    bad = [x for x in names if x not in _env_names()]
    if bad or not names:
        raise ValueError(f"unknown env {(bad or [a.env])[0]!r}; choose from {', '.join(_env_names())} or all")
    if a.env_steps:
        phys = [x for x in a.physics.split(",") if x]
        if not phys or any(x not in ("mjx", "mujoco") for x in phys):
            raise ValueError(f"--physics must list mjx and/or mujoco, got {a.physics!r}")
        bench.env_main(names, phys, _int_list(a.n_envs, "--n-envs"), a.out, a.repeats)
        return 0
    if len(names) != 1:
        raise ValueError("the chunk benchmark takes one --env")

    algos = [x for x in a.algo.split(",") if x]
    bad = [x for x in algos if x not in ALGOS]
    if bad or not algos:
        raise ValueError(f"unknown algo {(bad or [a.algo])[0]!r}; choose from {', '.join(ALGOS)}")
    scale = _int_list(a.scale_envs, "--scale-envs") if a.scale_envs.strip() else []
    bench.main(names[0], algos, _int_list(a.seeds, "--seeds"), a.schedule, a.out, a.repeats, a.cycles, scale,
               flops=not a.no_flops, devices=a.devices)
    return 0


def cmd_plot(a) -> int:
    from gcil_jax import plots

    out = a.out or os.path.join(a.run_dir, f"{a.what}_map.png" if a.what != "curve" else "coverage.png")
    if os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a folder; give a file name such as {os.path.join(out, a.what + '.png')}")
    path = {"coverage": plots.plot_coverage_map, "disc": plots.plot_disc_map,
            "curve": plots.plot_curve_from_run}[a.what](a.run_dir, out, goal=a.goal, seed_index=a.seed_index)
    print(f"wrote {path}")
    return 0


def cmd_experiment(a) -> int:
    from experiments import figures

    return figures.main(a.args)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["experiment"]:  # everything after it, --help included, goes to experiments.figures
        from experiments import figures

        return figures.main(argv[1:])
    a = parser().parse_args(argv)
    from gcil_jax.demos import DemoFileError
    from gcil_jax.driver import TrainingError

    try:
        return {"train": cmd_train, "eval": cmd_eval, "demos": cmd_demos, "plot": cmd_plot, "bench": cmd_bench,
                "experiment": cmd_experiment}[a.cmd](a)
    except (ValueError, DemoFileError, TrainingError, OSError) as e:  # OSError: unreadable / unwritable paths
        print(f"gcil-jax {a.cmd}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcil-jax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
