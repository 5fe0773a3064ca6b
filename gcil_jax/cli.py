"""Command line: ``gcil-jax train | sweep | eval | export | render | demos | plot | bench | experiment | compare``."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

T_START = time.time()  # when the command started: --time-to counts from here (imports and compile included)

from gcil_jax.config import FIELDS, SECTIONS, TASKS, Config, field_kind, flag_name, parse_value
from gcil_jax.experiments import ENVS, FIGURES
from gcil_jax.methods import ALGOS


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


def _env_names():
    return sorted(TASKS)  # not envs.REGISTRY: importing the tasks imports jax and mujoco (seconds for --help)


class _Parser(argparse.ArgumentParser):
    """argparse with a short error: the one line that matters and where the usage is."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _field_type(f):
    """The argparse type of config field ``f`` (``config.parse_value``: token, choices, range)."""
    def parse(s: str):
        try:
            return parse_value(f, s)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


TASK_OPTIONS = [f for f in FIELDS.values() if f.metadata["section"] == "task" and f.name != "env"]


def _metavar(f):
    return "{" + ",".join(f.metadata["choices"]) + "}" if f.metadata["choices"] else "X"


def _default_text(f) -> str:
    v = getattr(Config(), f.name)
    return f.metadata["none"] if v is None else str(v)


def add_config_flags(p: argparse.ArgumentParser) -> None:
    """One flag per config field, grouped by section, from the fields' metadata."""
    groups = {s: p.add_argument_group(f"{s}: {what}") for s, what in SECTIONS.items()}
    for name, f in FIELDS.items():
        m = f.metadata
        if name in ("recipe", "recipe_version"):
            continue  # --recipe is a flag of its own (above); the version comes from the recipe file
        kind, default = field_kind(f), f.default
        shown = m["none"] if default is None else ",".join(map(str, default)) if kind == "sizes" else default
        if kind == "bool":
            shown = "on" if default else "off"
        help_ = f"{m['help']} (base: {shown})"
        kw = dict(default=argparse.SUPPRESS, help=help_, dest=name)  # absent unless given: None is a value
        if kind == "bool":
            kw["action"] = argparse.BooleanOptionalAction
        elif name == "env":
            kw["choices"] = _env_names()
        elif m["choices"] is not None:
            kw["choices"] = m["choices"]
        else:
            kw["type"] = _field_type(f)
            kw["metavar"] = {"int": "N", "float": "X", "sizes": "N,N", "str": "FILE" if name == "demos" else "S"}[kind]
        groups[m["section"]].add_argument(f"--{flag_name(name)}", **kw)


def _distributed_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("several processes (docs/scaling.md)")
    g.add_argument("--distributed", action="store_true",
                   help="one process of a multi-process run: its rows go over every process's devices; the "
                        "coordinator, process count and id come from the flags below, the JAX_COORDINATOR_ADDRESS / "
                        "JAX_NUM_PROCESSES / JAX_PROCESS_ID variables, or a SLURM or Open MPI job")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT", help="process 0's address (implies --distributed)")
    g.add_argument("--num-processes", type=_positive_int, default=None, metavar="N", help="how many processes")
    g.add_argument("--process-id", type=_int_at_least(0), default=None, metavar="I", help="this process's index")


def checkpoint_flag(p: argparse.ArgumentParser, what: str = "") -> None:
    p.add_argument("--checkpoint", default="best", metavar="best|latest|STEP",
                   help=f"which saved policy{what}: best (highest evaluation coverage, kept beside the two newest; "
                        "the default), latest, or a step number (the folders in RUN_DIR/checkpoints)")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="gcil-jax", description=__doc__.split("\n")[0] + " Goal-conditioned imitation learning in JAX.")
    from gcil_jax import __version__

    p.add_argument("--version", action="version", version=f"gcil-jax {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{train,sweep,eval,export,render,demos,plot,bench,experiment,compare}")

    t = sub.add_parser("train", help="train a goal-conditioned policy", description=(
        "Train with one fused, jitted program per chunk (rollouts, replay, hindsight, updates), vmapped over "
        "seeds. The config resolves in layers: base defaults < the task's recipe (--recipe, default: the "
        "task's best; gcil_jax/recipes/TASK.toml) < --config FILE.toml < flags. Defaults shown below are the "
        "base values; --print-config shows the resolved config. Writes config.json, metrics.csv/.jsonl, "
        "coverage.png and checkpoints into --out and locks it while running. Ctrl-C saves a checkpoint; "
        "continue with --resume DIR."))
    r = t.add_argument_group("recipe, config file and run directory")
    r.add_argument("--recipe", default=None, metavar="NAME",
                   help="the task's recipe: the default is what learns best there (tuned; on Block Pusher lean: half "
                        "an update per env step, 2x128 networks, 3-step returns, beside tuned), paper (the authors' "
                        "settings), fast (the figures' and benchmarks' preset); see docs/configuration.md")
    r.add_argument("--config", default=None, metavar="FILE.toml", help="a full or partial config (as --print-config writes it)")
    r.add_argument("--print-config", action="store_true", help="print the resolved config as TOML and exit")
    r.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/ENV_ALGO_TIME)")
    r.add_argument("--overwrite", action="store_true",
                   help="start afresh in an --out that holds another run, deleting its checkpoints and metrics "
                        "(without it such an --out is refused)")
    r.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its newest intact checkpoint (its config.json is used; "
                        "only --total-steps, --devices, --tensorboard, --wandb and --no-progress may change, other flags "
                        "must agree with it)")
    r.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events to DIR/tb")
    r.add_argument("--wandb", default=None, choices=("offline", "online"),
                   help="also log to Weights & Biases (pip install 'gcil-jax[wandb]'): offline writes DIR/wandb "
                        "without a network (upload later with wandb sync), online streams; resumes continue the "
                        "same W&B run")
    r.add_argument("--wandb-project", default="gcil-jax", metavar="NAME", help="W&B project (default gcil-jax)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar, only the line per evaluation (the default when stdout is not a terminal)")
    _distributed_flags(t)
    add_config_flags(t)

    sw = sub.add_parser("sweep", help="train a grid of config values x seeds as one compiled program per shape",
                        description=(
        "Every combination of the --grid values, each with --seeds seeds, trained as one vmapped program: values "
        "that change no array shape (learning rates, delta, polyak, gamma, relabel probabilities, exploration "
        "noise, gradient-penalty and BC weights, expert noise) are per-row values of the learner, so the whole grid "
        "x seeds compiles once and is split over the devices; values that change shapes or switches (widths, "
        "batch, n-envs, ...) make one program per setting. The other flags configure every point as for train. "
        "Writes DIR/sweep.json, one run directory per point (DIR/NAME, readable by eval, render, train --resume), "
        "DIR/summary.csv/.md (final coverage mean ± std, IQM with a 95%% bootstrap interval) and DIR/sweep.png. "
        "Ctrl-C saves checkpoints; continue with --resume DIR."))
    sg = sw.add_argument_group("grid, recipe and sweep directory")
    sg.add_argument("--grid", default=None, metavar="'FIELD=V1,V2 ...'",
                    help="the sweep axes: space-separated FIELD=V1,V2,... (config fields as in the flags below, e.g. "
                         "'delta=0.1,0.3 actor_lr=1e-4,1e-3'; sizes as 64x64)")
    sg.add_argument("--recipe", default=None, metavar="NAME", help="the task's recipe, as for train")
    sg.add_argument("--config", default=None, metavar="FILE.toml", help="a full or partial config, as for train")
    sg.add_argument("--out", default=None, metavar="DIR", help="sweep directory (default runs/sweep_ENV_ALGO_TIME)")
    sg.add_argument("--overwrite", action="store_true", help="start afresh in an --out that holds another sweep")
    sg.add_argument("--resume", default=None, metavar="DIR",
                    help="continue the sweep in DIR (its sweep.json is used; only --devices and --no-progress may be given)")
    sg.add_argument("--no-progress", action="store_true", help="no progress bar (the default when stdout is not a terminal)")
    _distributed_flags(sw)
    add_config_flags(sw)

    e = sub.add_parser("eval", help="evaluate one of a run's checkpoints (coverage; default: the best)")
    e.add_argument("run_dir", metavar="RUN_DIR")
    checkpoint_flag(e)
    e.add_argument("--eval-noise", type=_field_type(FIELDS["eval_noise"]), default=None,
                   help="override the run's evaluation noise")

    xp = sub.add_parser("export", help="write a run's policy as a serialized jax.export function (loads with jax alone)",
                        description="Writes (obs [B, obs_dim], goal [B, goal_dim]) -> action [B, act_dim], the "
                                    "normaliser included, for any batch size B, lowered for CPU and CUDA. Load it with "
                                    "jax.export.deserialize(open(FILE, 'rb').read()).call(obs, goal).")
    xp.add_argument("run_dir", metavar="RUN_DIR")
    checkpoint_flag(xp)
    xp.add_argument("--seed-index", type=int, default=0, help="which of the run's seeds (default 0, the first)")
    xp.add_argument("--out", default=None, metavar="FILE", help="output file (default RUN_DIR/policy.jaxexport)")
    xp.add_argument("--platforms", default="cpu,cuda", help="comma-separated platforms to lower for (default cpu,cuda)")

    rd = sub.add_parser("render", help="roll a run's policy out and write a video (.gif or .mp4)",
                        description="Episodes of the deterministic policy from the task's start state, each until its goal "
                                    "is reached or the horizon ends: offscreen MuJoCo (headless EGL) for the MuJoCo "
                                    "tasks, a drawn top view for Four Rooms. Goals: --goal, or spread over the task's "
                                    "evaluation goals.")
    rd.add_argument("run_dir", metavar="RUN_DIR")
    checkpoint_flag(rd)
    rd.add_argument("--seed-index", type=int, default=0, help="which of the run's seeds (default 0, the first)")
    rd.add_argument("--goal", action="append", default=None, metavar="X,Y,...",
                    help="a goal (goal_dim comma-separated numbers; repeatable: one episode each; one that starts "
                         "with a minus sign as --goal=-18,-18)")
    rd.add_argument("--episodes", type=_positive_int, default=3, help="episodes without --goal (default 3)")
    rd.add_argument("--size", default="320x320", metavar="WxH", help="frame size in pixels (default 320x320)")
    rd.add_argument("--fps", type=_positive_int, default=25, help="frames per second (default 25)")
    rd.add_argument("--out", default=None, metavar="FILE.gif|FILE.mp4", help="output video (default RUN_DIR/policy.gif)")

    m = sub.add_parser("demos", help="write scripted-expert demonstrations to a .npz file")
    m.add_argument("--env", choices=_env_names(), default="four_rooms", help="task (default four_rooms)")
    for f in TASK_OPTIONS:  # the task's options, as for train
        m.add_argument(f"--{flag_name(f.name)}", type=_field_type(f), default=None, metavar=_metavar(f),
                       help=f"{f.metadata['help']} (default {_default_text(f)})")
    m.add_argument("--n", type=_field_type(FIELDS["n_demos"]), default=20, help="number of demonstrations (default 20)")
    m.add_argument("--out", default=None, help="output file (default demos.npz; with --minari none unless given)")
    m.add_argument("--minari", default=None, metavar="DATASET_ID",
                   help="also write a local Minari dataset (e.g. gcil_jax/four_rooms/expert-v0; in "
                        "$MINARI_DATASETS_PATH or ~/.minari/datasets); train from it with --demos minari:DATASET_ID")
    m.add_argument("--seed", type=int, default=0, help="goal-sampling seed (default 0)")
    m.add_argument("--state-only", action="store_true", help="omit the actions")
    m.add_argument("--eps", type=_field_type(FIELDS["demo_eps"]), default=None, help="sub-optimal expert: probability of a uniform random action")
    m.add_argument("--sigma", type=_field_type(FIELDS["demo_sigma"]), default=None, help="sub-optimal expert: std of Gaussian noise added to the expert action")
    m.add_argument("--suboptimal", action="store_true",
                   help="use the paper's (eps, sigma) for the task: four_rooms (0.4, 1.5), block_pusher (0.5, 0.3), "
                        "fetch_pick_and_place (0.4, 0.2), fetch_stack_two (0.1, 0)")

    b = sub.add_parser("bench", help="throughput of the fused chunk (compile time, updates/s, env steps/s, FLOP/s, memory, scaling)",
                       description="Times the fused chunk per method and seed count: compile time, updates/s, env steps/s, "
                                   "achieved FLOP/s (XLA cost analysis) as a fraction of this machine's measured matmul rate at "
                                   "the same layer size, memory; then the scaling curve over parallel envs. Medians of --repeats "
                                   "timed calls after a warm-up. Or, with --env-steps, the environments alone; with --time-to, the seconds to a "
                                   "coverage level.")
    b.add_argument("--env", default="four_rooms", help="task (default four_rooms)")
    b.add_argument("--algo", default=None, help="comma-separated methods (default goalgail,her; --time-to: one, "
                                                "default the recipe's)")
    b.add_argument("--seeds", default=None, help="comma-separated seed counts (default 1,5,10; --time-to: one count, "
                                                 "default 5)")
    b.add_argument("--recipe", default=None,
                   help="the task's recipe (default fast: 2x64, the figures' preset; tuned: the training default; "
                        "paper: the authors' sizes and schedule; --time-to: default the task's default)")
    b.add_argument("--cycles", type=_field_type(FIELDS["cycles_per_chunk"]), default=2, help="cycles per timed chunk (default 2)")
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
    b.add_argument("--time-to", type=float, default=None, metavar="COVERAGE",
                   help="time to a result instead: train the recipe on --seeds seeds and report the seconds from the "
                        "command to each seed's first evaluation at or above COVERAGE (compile included), beside "
                        "the authors' budget at the measured update rate")
    b.add_argument("--budget-s", type=float, default=3600.0,
                   help="with --time-to: stop after this many seconds from the command (default 3600)")
    b.add_argument("--seed", type=int, default=0, metavar="N",
                   help="with --time-to: the first seed (seeds N, N+1, ...; default 0), so that each seed can be "
                        "timed as its own one-seed command")
    b.add_argument("--n-envs", default="1,64,512", help="with --env-steps: parallel envs (default 1,64,512)")

    x = sub.add_parser("experiment", help="reproduce one of the paper's figures (or all; report: docs/figures.md)",
                       description="Reproduce one of the paper's figures: its runs (resumable; identical runs of other "
                                   "figures are reused), curves.csv/.png and summary.json/.md with a one-line claim.")
    x.add_argument("name", choices=FIGURES + ("all", "report", "redraw"),
                   help="figure to run; all = every figure; report = gather every summary into docs/figures.md; "
                        "redraw = redraw every figure from its curves.csv (curve panels, table, claim), then report")
    x.add_argument("--env", default="four_rooms", help=f"task, comma-separated, or all ({', '.join(ENVS)}); default four_rooms")
    x.add_argument("--quick", action="store_true", help="the CPU-minutes version (fewer seeds, short budget)")
    x.add_argument("--seeds", type=_field_type(FIELDS["seeds"]), default=None,
                   help="vmapped seeds (default 5; --quick: 3 on Four Rooms, 2 on MuJoCo tasks)")
    x.add_argument("--total-steps", type=_field_type(FIELDS["total_steps"]), default=None,
                   help="env steps per run (default: per task)")
    x.add_argument("--recipe", default=None,
                   help="the task's recipe (default: its experiments recipe, fast: the committed figures; "
                        "tuned: the training default; paper: the authors')")
    x.add_argument("--eval-noise", type=_field_type(FIELDS["eval_noise"]), default=None,
                   help="Gaussian action noise during evaluation (default: the recipe's, 0 but for Four Rooms' "
                        "paper recipe, the authors' protocol: 0.15)")
    x.add_argument("--out", default=None, help="output folder (default results/figures/ENV/NAME[_RECIPE][_quick], "
                                               "no _RECIPE for the task's experiments recipe)")
    x.add_argument("--root", default="results/figures", help="where the per-figure folders go (default results/figures)")

    c = sub.add_parser("compare", help="train config variants (or read run directories) and plot them together",
                       description="Variants x vmapped seeds on one task -> curves.csv/.png, with the authors' logged "
                                   "curves where they exist.")
    c.add_argument("variants", nargs="*", help="LABEL:key=value,... (config fields; sizes as 64/64); each variant "
                                                "gets the recipe's settings for its method")
    c.add_argument("--out", required=True, help="output folder")
    c.add_argument("--from-run", action="append", default=[], metavar="LABEL=DIR",
                   help="plot an existing run directory instead of training (repeatable; runs given the same LABEL "
                        "are pooled as seeds of one curve)")
    c.add_argument("--seeds", type=_field_type(FIELDS["seeds"]), default=3, help="vmapped seeds (default 3)")
    c.add_argument("--total-steps", type=_field_type(FIELDS["total_steps"]), default=600_000,
                   help="env steps per variant (default 600000)")
    c.add_argument("--env", default="four_rooms", help="task every variant trains on (default four_rooms)")
    c.add_argument("--recipe", default=None, help="the task's recipe (default: its experiments recipe, fast)")
    c.add_argument("--title", default="", help="figure title")
    c.add_argument("--no-reference", action="store_true", help="leave out the authors' logged curves")

    pl = sub.add_parser("plot", help="figures from a run directory")
    pl.add_argument("what", choices=("coverage", "disc", "curve"),
                    help="coverage: evaluation cells reached / not reached (Figure 2); disc: D(s, g) over the map "
                         "for one goal (Figure 6); curve: coverage against env steps")
    pl.add_argument("run_dir", metavar="RUN_DIR")
    pl.add_argument("--goal", type=_point, default=None, help="goal x,y for the discriminator map (default: a far corner)")
    pl.add_argument("--seed-index", type=int, default=0, help="which seed of the run to draw (default 0)")
    pl.add_argument("--out", default=None, help="output PNG (default RUN_DIR/coverage_map.png, disc_map.png or coverage.png)")
    checkpoint_flag(pl, " (coverage and disc maps)")
    for sp in sub.choices.values():
        sp.add_argument("--no-compile-cache", action="store_true",
                        help="do not read or write the persistent compilation cache, nor the exported chunk kept beside it (default: on, in "
                             "~/.cache/gcil-jax/xla or $GCIL_JAX_CACHE_DIR; GCIL_JAX_COMPILE_CACHE=0 also turns it off)")
    p.subcommands = sub.choices
    return p


def _parse(argv: list[str]) -> argparse.Namespace:
    """Parsed arguments; an unknown flag is reported by its subcommand, with the nearest flag."""
    import difflib

    p = parser()
    a, extra = p.parse_known_args(argv)
    if extra:
        sp = p.subcommands[a.cmd]
        flags = [o for act in sp._actions for o in act.option_strings]
        unknown = next((x.split("=")[0] for x in extra if x.startswith("-")), None)
        near = difflib.get_close_matches(unknown, flags, n=1) if unknown else []
        sp.error(f"unrecognized arguments: {' '.join(extra)}" + (f" (did you mean {near[0]}?)" if near else ""))
    return a


def _point(s: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y, got {s!r}") from None
    return (x, y)


def _flag_layer(a: argparse.Namespace, derived: bool = True) -> dict:
    """The config fields given as flags (with ``derived``, also those a flag implies)."""
    layer = {name: getattr(a, name) for name in FIELDS if hasattr(a, name) and name != "recipe"}
    if derived and "hidden" in layer and "disc_hidden" not in layer:  # --hidden sizes the discriminator alike
        layer["disc_hidden"] = layer["hidden"]
    return layer


def _train_config(a: argparse.Namespace, point: dict | None = None) -> Config:
    """The config the flags resolve to (a sweep's ``point`` values on top of them)."""
    from gcil_jax import recipes
    from gcil_jax.config import foreign_options

    file_layer = recipes.load_config_file(a.config) if a.config else {}
    flags = _flag_layer(a)
    layers = ((file_layer,) if a.config else ()) + (flags,)
    point = dict(point or {})
    if "hidden" in point and "disc_hidden" not in point and "disc_hidden" not in flags:
        point["disc_hidden"] = point["hidden"]  # as --hidden does
    cfg = recipes.resolve(recipe=a.recipe, layers=layers + ((point,) if point else ()))
    foreign = foreign_options(cfg.env, {**flags, **point}) + foreign_options(cfg.env, file_layer, changed_only=True)
    if foreign:
        raise ValueError("; ".join(foreign))
    if cfg.demos and not cfg.uses_demos:
        raise ValueError(f"--algo {cfg.algo} learns without demonstrations: drop --demos (or pick "
                         "goalgail, gail, bc or bc_her)")
    return cfg


RESUME_MAY_CHANGE = ("total_steps", "devices")  # besides --tensorboard, --wandb and --no-progress


def _shown(v) -> str:
    return ",".join(map(str, v)) if isinstance(v, tuple) else "builtin" if v is None else str(v)


def _resume_config(a: argparse.Namespace) -> Config:
    """The stored config of ``--resume DIR`` with the flags a resume may change; any other flag
    that contradicts it is refused, naming it."""
    from gcil_jax.rundir import load_run_config

    for flag, given in (("--recipe", a.recipe), ("--config", a.config), ("--overwrite", a.overwrite),
                        ("--out", a.out is not None and os.path.abspath(a.out or ".") != os.path.abspath(a.resume))):
        if given:
            raise ValueError(f"--resume continues the run in {a.resume!r} with its own config.json: drop {flag}")
    if not os.path.exists(a.resume):
        raise ValueError(f"cannot resume: {a.resume!r} does not exist")
    from gcil_jax.rundir import lock_holder

    holder = lock_holder(a.resume)
    if holder is not None:  # a live run (perhaps still compiling, before its config.json)
        raise ValueError(f"cannot resume {a.resume!r}: it is being written by another gcil-jax process ({holder})")
    if not os.path.exists(os.path.join(a.resume, "config.json")):
        raise ValueError(f"cannot resume: {a.resume!r} has no config.json")
    cfg = load_run_config(a.resume, rebuild=True)
    flags = _flag_layer(a, derived=False)
    differ = [f"--{flag_name(k)} {_shown(v)} (the run has {_shown(getattr(cfg, k))})" for k, v in flags.items()
              if k not in RESUME_MAY_CHANGE and v != getattr(cfg, k)]
    if differ:
        raise ValueError(f"--resume keeps the run's config; these flags contradict it: {'; '.join(differ)}. "
                         f"Only {', '.join('--' + flag_name(k) for k in RESUME_MAY_CHANGE)}, --tensorboard, --wandb and "
                         "--no-progress may change on resume; start a new run (--out) for the rest")
    total = flags.get("total_steps")
    if total is not None and total != cfg.total_steps:
        if cfg.lr_decay != "none":
            print(f"note: --lr-decay {cfg.lr_decay} spans --total-steps; the learning rates from here on follow "
                  f"the schedule for {total:,} env steps, not {cfg.total_steps:,}", file=sys.stderr)
        cfg = dataclasses.replace(cfg, total_steps=total)
    if "devices" in flags:  # a resource setting: the run may continue on another machine
        cfg = dataclasses.replace(cfg, devices=flags["devices"])
    return cfg


def _check_out(out: str, flag: str = "--out", folder: bool = True) -> None:
    """A usable output path (a run folder, or with ``folder=False`` a file), checked before
    anything is built or compiled."""
    if not out.strip():
        raise ValueError(f"{flag} must name a {'folder' if folder else 'file'}, got ''")
    if folder and os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"{flag} {out!r} is a file, not a folder: give a folder for the run's files")
    if not folder and os.path.isdir(out):
        raise ValueError(f"{flag} {out!r} is a folder; give a file name such as {os.path.join(out, 'demos.npz')}")
    parent = os.path.dirname(os.path.abspath(out))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ValueError(f"{flag} {out!r} lies under {parent!r}, which is a file")
    if not os.access(parent if not os.path.exists(out) else out, os.W_OK):
        raise ValueError(f"{flag} {out!r}: {parent if not os.path.exists(out) else out!r} is not writable")


def cmd_train(a) -> int:
    if a.resume is not None:
        _check_out(a.resume, "--resume")
        cfg, out = _resume_config(a), a.resume
    else:
        cfg = _train_config(a)
        out = a.out if a.out is not None else os.path.join("runs", f"{cfg.env}_{cfg.algo}_{time.strftime('%Y%m%d-%H%M%S')}")
    if a.print_config:
        from gcil_jax.recipes import to_toml

        print(to_toml(cfg), end="")
        return 0
    _check_out(out)
    from gcil_jax.driver import run

    from gcil_jax.distributed import is_main

    if is_main():
        print(f"run directory: {out}", flush=True)
    # a bar only on a terminal; a line per evaluation always (pipes, tee, nohup and CI get those alone)
    res = run(cfg, out, resume=a.resume is not None, tensorboard=a.tensorboard, wandb=a.wandb,
              wandb_project=a.wandb_project,
              progress=not a.no_progress and sys.stdout.isatty(), overwrite=a.overwrite)
    return 130 if res.status == "interrupted" else 0


def cmd_sweep(a) -> int:
    from gcil_jax import sweep

    if a.resume is not None:
        given = [f for f, v in (("--grid", a.grid), ("--recipe", a.recipe), ("--config", a.config),
                                ("--overwrite", a.overwrite), ("--out", a.out)) if v]
        flags = _flag_layer(a, derived=False)
        given += [f"--{flag_name(k)}" for k in flags if k != "devices"]
        if given:
            raise ValueError(f"--resume continues the sweep in {a.resume!r} with its own sweep.json: drop "
                             f"{', '.join(given)} (only --devices and --no-progress may be given)")
        _check_out(a.resume, "--resume")
        from gcil_jax.rundir import lock_holder

        grid, points = sweep.read_spec(a.resume)
        for p in points:
            holder = lock_holder(os.path.join(a.resume, p.name))
            if holder is not None:
                raise ValueError(f"cannot resume {a.resume!r}: {p.name} is being written by another gcil-jax process ({holder})")
        if "devices" in flags:
            points = [dataclasses.replace(p, cfg=dataclasses.replace(p.cfg, devices=flags["devices"])) for p in points]
        out = a.resume
    else:
        if not a.grid:
            raise ValueError("give --grid 'FIELD=V1,V2 ...' (or --resume DIR)")
        grid = sweep.parse_grid(a.grid)
        clash = [k for k in grid if hasattr(a, k)]
        if clash:
            raise ValueError(f"--{flag_name(clash[0])} is a flag and a --grid axis: give it in one place")
        points = sweep.make_points(grid, lambda values: _train_config(a, values))
        c0 = points[0].cfg
        out = a.out if a.out is not None else os.path.join("runs", f"sweep_{c0.env}_{c0.algo}_{time.strftime('%Y%m%d-%H%M%S')}")
        _check_out(out)
    from gcil_jax.distributed import is_main

    if is_main():
        print(f"sweep directory: {out}", flush=True)
    summary = sweep.run_sweep(out, grid, points, resume=a.resume is not None, overwrite=a.overwrite,
                              progress=not a.no_progress and sys.stdout.isatty(), command=_command_line(a))
    if is_main():
        print(f"wrote {os.path.join(out, 'summary.md')}", flush=True)
    return 130 if any(e["status"] == "interrupted" for e in summary["points"]) else 0


def cmd_eval(a) -> int:
    from gcil_jax.driver import evaluate_run

    print(json.dumps(evaluate_run(a.run_dir, a.eval_noise, checkpoint=a.checkpoint), indent=2))
    return 0


def cmd_export(a) -> int:
    from gcil_jax.policy import load_policy

    out = a.out if a.out is not None else os.path.join(a.run_dir, "policy.jaxexport")
    _check_out(out, folder=False)
    platforms = tuple(p.strip() for p in a.platforms.split(",") if p.strip())
    if not platforms or any(p not in ("cpu", "cuda", "rocm", "tpu") for p in platforms):
        raise ValueError(f"--platforms {a.platforms!r}: give some of cpu, cuda, rocm, tpu, comma-separated")
    pi = load_policy(a.run_dir, checkpoint=a.checkpoint, seed_index=a.seed_index)
    pi.export(out, platforms=platforms)
    print(f"wrote {out}: seed {pi.info['seed']}, checkpoint step {pi.info['step']} (iteration {pi.info['iteration']}, "
          f"{pi.info['checkpoint']}); (obs [B, {pi.obs_dim}], goal [B, {pi.goal_dim}]) -> action [B, {pi.act_dim}] "
          f"for {', '.join(platforms)}")
    return 0


def cmd_render(a) -> int:
    import numpy as np

    from gcil_jax.video import FORMATS, rollout_frames, write_video

    out = a.out if a.out is not None else os.path.join(a.run_dir, "policy.gif")
    if os.path.splitext(out)[1].lower() not in FORMATS:
        raise ValueError(f"--out {out!r}: give a .gif or .mp4 file name")
    _check_out(out, folder=False)
    try:
        w, h = (int(x) for x in a.size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {a.size!r}: give WIDTHxHEIGHT, e.g. 320x320") from None
    from gcil_jax.policy import load_policy

    pi = load_policy(a.run_dir, checkpoint=a.checkpoint, seed_index=a.seed_index)
    from gcil_jax.config import make_env

    task = make_env(pi.cfg)
    if a.goal:
        goals = []
        for g in a.goal:
            try:
                v = [float(x) for x in g.split(",")]
            except ValueError:
                v = []
            if len(v) != pi.goal_dim or not np.isfinite(v).all():
                raise ValueError(f"--goal {g!r}: give {pi.goal_dim} comma-separated numbers for {pi.cfg.env}")
            goals.append(v)
        goals = np.asarray(goals, np.float32)
    else:
        pool = np.asarray(task.eval_goals())
        goals = pool[np.linspace(0, len(pool) - 1, a.episodes).round().astype(int)]
    frames, episodes = rollout_frames(pi, goals, width=w, height=h, task=task)
    write_video(out, frames, fps=a.fps)
    reached = sum(e["success"] for e in episodes)
    print(f"wrote {out}: {len(frames)} frames, {len(episodes)} episode{'s' if len(episodes) > 1 else ''} "
          f"({reached} reached the goal); seed {pi.info['seed']}, checkpoint step {pi.info['step']}")
    return 0


def cmd_demos(a) -> int:
    from gcil_jax.config import foreign_options

    from gcil_jax.config import make_env

    given = {f.name: getattr(a, f.name) for f in TASK_OPTIONS if getattr(a, f.name) is not None}
    foreign = foreign_options(a.env, given)
    if foreign:
        raise ValueError("; ".join(foreign))
    out = a.out if a.out is not None or a.minari is not None else "demos.npz"
    if out is not None:
        _check_out(out, folder=False)
    if a.minari is not None and a.state_only:
        raise ValueError("--minari with --state-only: Minari episodes hold actions; write the dataset with them and "
                         "train state-only with --disc-input sg or ssg (the actions are then never read)")
    if a.minari is not None:
        try:
            import minari  # noqa: F401
        except ImportError:
            raise ValueError("--minari needs Minari: pip install 'gcil-jax[minari]'") from None
    from gcil_jax import demos as dm

    env = make_env(Config(env=a.env, **given))
    e, sig = dm.SUBOPTIMAL.get(a.env, (0.0, 0.0)) if a.suboptimal else (0.0, 0.0)
    e = a.eps if a.eps is not None else e
    sig = a.sigma if a.sigma is not None else sig
    eps = dm.generate(env, a.n, seed=a.seed, eps=e, sigma=sig)
    where = []
    if out is not None:
        dm.save(out, env, eps, include_actions=not a.state_only)
        where.append(out)
    if a.minari is not None:
        dm.save_minari(a.minari, env, eps)
        where.append(f"the Minari dataset {a.minari} (--demos minari:{a.minari})")
    import numpy as np

    succ = np.asarray(env.is_success(eps.ag[np.arange(a.n), eps.length], eps.goal)).mean()
    noise = f", eps {e}, sigma {sig}" if (e or sig) else ""
    print(f"wrote {a.n} {a.env} demonstrations to {' and '.join(where)} (mean length {float(np.mean(eps.length)):.1f}, "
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
        raise ValueError("the chunk benchmark takes one --env" if a.time_to is None else "--time-to takes one --env")
    if a.time_to is not None:
        return _time_to(a, names[0])
    algos = [x for x in (a.algo if a.algo is not None else "goalgail,her").split(",") if x]
    bad = [x for x in algos if x not in ALGOS]
    if bad or not algos:
        raise ValueError(f"unknown algo {(bad or [a.algo])[0]!r}; choose from {', '.join(ALGOS)}")
    scale = _int_list(a.scale_envs, "--scale-envs") if a.scale_envs.strip() else []
    bench.main(names[0], algos, _int_list(a.seeds if a.seeds is not None else "1,5,10", "--seeds"), a.recipe if a.recipe is not None else "fast", a.out, a.repeats, a.cycles, scale,
               flops=not a.no_flops, devices=a.devices)
    return 0


def _time_to(a, env: str) -> int:
    from gcil_jax import timeto

    if not 0.0 < a.time_to <= 1.0:
        raise ValueError(f"--time-to {a.time_to}: give a coverage in (0, 1]")
    if not a.budget_s > 0:
        raise ValueError(f"--budget-s {a.budget_s}: give a positive number of seconds")
    seeds = _int_list(a.seeds if a.seeds is not None else "5", "--seeds")
    if len(seeds) != 1:
        raise ValueError(f"--seeds {a.seeds!r}: --time-to trains one run, give one seed count")
    if a.algo is not None and (a.algo not in ALGOS):
        raise ValueError(f"--algo {a.algo!r}: --time-to takes one of {', '.join(ALGOS)}")
    timeto.main(env, a.time_to, seeds[0], a.recipe, a.algo, a.budget_s, a.devices, a.out, T_START,
                command=_command_line(a), seed=a.seed)
    return 0


def cmd_plot(a) -> int:
    from gcil_jax import plots

    out = a.out or os.path.join(a.run_dir, f"{a.what}_map.png" if a.what != "curve" else "coverage.png")
    if os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a folder; give a file name such as {os.path.join(out, a.what + '.png')}")
    path = {"coverage": plots.plot_coverage_map, "disc": plots.plot_disc_map,
            "curve": plots.plot_curve_from_run}[a.what](a.run_dir, out, goal=a.goal, seed_index=a.seed_index,
                                                       checkpoint=a.checkpoint)
    print(f"wrote {path}")
    return 0


def _command_line(a) -> str:
    """The command as the user typed it (for the records that say how a result was made)."""
    import shlex

    return "gcil-jax " + " ".join(shlex.quote(x) for x in a.argv)


def cmd_experiment(a) -> int:
    from gcil_jax.experiments import figures

    return figures.run_cli(a, _command_line(a))


def cmd_compare(a) -> int:
    from gcil_jax.experiments import compare

    return compare.run_cli(a)


DEBUG_ENV = "GCIL_JAX_TRACEBACK"  # set to 1 to see the traceback behind an error line


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())  # a multi-line library message on one line
    return text or type(e).__name__


class _MainThreadStderr:
    """``sys.stderr`` for the main thread only.  After a failed checkpoint read or write,
    tensorstore's pending callbacks reach orbax's closed event loop and each prints a traceback
    from its own thread; the error line (main thread) says what happened."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text):
        import threading

        return self.stream.write(text) if threading.current_thread() is threading.main_thread() else len(text)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    a = _parse(argv)
    a.argv = argv
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    if not debug:  # orbax and absl log failures with tracebacks of their own; the error line says it all
        import logging

        logging.getLogger("absl").setLevel(logging.CRITICAL)
    from gcil_jax.rundir import TrainingError

    if not a.no_compile_cache:
        from gcil_jax import compile_cache

        compile_cache.enable()
    try:
        if a.cmd in ("train", "sweep"):  # before anything touches a device
            from gcil_jax import distributed

            distributed.initialize(a.coordinator, a.num_processes, a.process_id,
                                   auto=a.distributed or a.coordinator is not None)
        return {"train": cmd_train, "sweep": cmd_sweep, "eval": cmd_eval, "export": cmd_export, "render": cmd_render, "demos": cmd_demos, "plot": cmd_plot, "bench": cmd_bench,
                "experiment": cmd_experiment, "compare": cmd_compare}[a.cmd](a)
    except (ValueError, TrainingError, OSError) as e:  # DemoFileError is a ValueError; OSError: paths, full disk
        if debug:
            raise
        print(f"gcil-jax {a.cmd}: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:
        print(f"gcil-jax: {e or 'interrupted'}; rerun the same command to resume", file=sys.stderr)
        return 130
    except Exception as e:  # a bug: still one line, with the way to the traceback
        if debug:
            raise
        print(f"gcil-jax {a.cmd}: unexpected error: {type(e).__name__}: {_one_line(e)} (rerun with "
              f"{DEBUG_ENV}=1 for the traceback, and please report it)", file=sys.stderr)
        return 1


def entry() -> None:
    """The ``gcil-jax`` command: :func:`main`, with other threads' stderr and XLA's C++ log
    silenced for the process's life (see :class:`_MainThreadStderr`) unless GCIL_JAX_TRACEBACK
    is set or the user set TF_CPP_MIN_LOG_LEVEL."""
    if os.environ.get(DEBUG_ENV, "") in ("", "0"):
        sys.stderr = _MainThreadStderr(sys.stderr)
        quiet_xla_log()
    sys.exit(main())


def quiet_xla_log() -> None:
    """Hide XLA's C++ log unless the user set TF_CPP_MIN_LOG_LEVEL. It says nothing a user acts
    on: its errors reach Python as exceptions, which the one-line error names. On some CPUs (e.g.
    AVX-512 AMD) its AOT loader prints, at ERROR level, a long machine-feature notice for every
    executable read back from the compilation cache (which then loads and runs); level 3 (fatal
    only) hides it, level 2 does not."""
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")


if __name__ == "__main__":
    entry()
