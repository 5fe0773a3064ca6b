"""The Python driver: chunks in a loop; progress, evaluation, logs, plots, checkpoints.

Everything numeric happens inside the compiled chunk; this loop only moves small metric
dictionaries to the host.  The run directory's files: :mod:`gcil_jax.rundir`; building and
restoring the program: :mod:`gcil_jax.runs`.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import shutil
import signal
import time
from typing import Callable

import jax
import numpy as np

from gcil_jax import buffer as rb
from gcil_jax import checkpoint as ckpt
from gcil_jax import learner as budget
from gcil_jax import sharding
from gcil_jax.config import Config, make_env
from gcil_jax.plots import coverage_curve
from gcil_jax.rundir import (DEMOS_COPY, RUN_FILES, RunLock, TrainingError, append_row,  # noqa: F401  (public)
                             load_run_config, read_rows, remove_run_files, store_demos, write_rows, write_run_info)
from gcil_jax.runs import build, check_buffer_fits, evaluate_run, load_demos, restore_run, seed_ids  # noqa: F401


@dataclasses.dataclass
class RunResult:
    """What :func:`run` returns: the metric rows it logged, the final learner state and how
    the run ended.  ``learner`` is the state as the compiled chunk holds it: its leading
    seed axis is padded to a multiple of the devices it was split over (see
    ``train.padded_seeds``), so with ``cfg.seeds`` not divisible by them its rows past
    ``cfg.seeds`` are copies of the last seed; slice ``[: cfg.seeds]`` for the real seeds.
    Checkpoints store only the real seeds."""

    rows: list[dict]
    learner: object
    status: str  # "done" | "interrupted" | "stopped"


def _as_f32(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float32) if np.issubdtype(a.dtype, np.floating) else a


def metrics_row(cfg: Config, fns, learner, it: int, infos: list[dict]) -> dict:
    """Iteration ``it``'s metrics row: evaluation per seed and mean (coverage and the task's
    companions: Block Pusher's goal_coverage, Pick & Place's coverage_50), the mean of the
    iteration's chunk infos, and the evaluation's wall time."""
    te = time.perf_counter()
    metrics = {k: np.asarray(v) for k, v in fns.evaluate_metrics(learner).items()}
    eval_s = time.perf_counter() - te
    row = {"iteration": it, "env_steps": int(np.asarray(learner.env_steps)[0]),
           "updates": int(np.asarray(learner.updates)[0]), "coverage": float(metrics["coverage"].mean())}
    row.update({f"coverage_seed{cfg.seed + i}": float(c) for i, c in enumerate(metrics["coverage"])})
    for name, vals in metrics.items():
        if name != "coverage":
            row[name] = float(vals.mean())
            row.update({f"{name}_seed{cfg.seed + i}": float(c) for i, c in enumerate(vals)})
    row.update({k: float(np.mean([np.mean(x[k]) for x in infos])) for k in infos[0]})
    row["eval_s"] = round(eval_s, 3)
    return row


def _resume(cfg: Config, out: str, mgr, learner, n_dev: int, log):
    """The learner, checkpoint meta and metrics rows a resumed run continues from: the newest
    intact checkpoint (damaged newer steps are moved to ``damaged_checkpoints/``); the metrics
    log is cut back to that checkpoint's iteration (or rebuilt from the rows it carries)."""
    learner, meta, step, damaged = ckpt.restore_intact(mgr, learner, seeds=cfg.seeds, log=log)
    meta["step"] = step
    if damaged:
        aside = os.path.join(out, "damaged_checkpoints")
        os.makedirs(aside, exist_ok=True)
        for s in damaged:
            shutil.move(os.path.join(out, "checkpoints", str(s)), os.path.join(aside, f"{s}_{time.strftime('%Y%m%d-%H%M%S')}"))
        mgr.reload()
        log(f"resuming from step {step}, the newest intact checkpoint; the damaged "
            f"step{'s' if len(damaged) > 1 else ''} {', '.join(map(str, damaged))} moved to {aside}")
    logged = [r for r in read_rows(os.path.join(out, "metrics.jsonl"), tolerant=True) if r["iteration"] <= meta["iteration"]]
    rows = meta.get("rows", logged)  # checkpoints carry the rows up to their iteration
    if [r["iteration"] for r in logged] != [r["iteration"] for r in rows]:
        log(f"note: metrics.jsonl held {len(logged)} row{'s' if len(logged) != 1 else ''} up to this checkpoint, the "
            f"checkpoint {len(rows)}: the log is rebuilt from the checkpoint")
    write_rows(out, rows)
    log(f"resumed {out} at iteration {meta['iteration']} chunk {meta['chunk']} "
        f"({int(np.asarray(learner.env_steps)[0])} env steps)")
    if meta.get("devices", n_dev) != n_dev:  # older checkpoints do not say
        log(f"note: this run was split over {meta['devices']} device{'s' if meta['devices'] > 1 else ''} and "
            f"continues over {n_dev}: the numbers from here on may differ in float rounding from an unbroken "
            f"run (pass --devices {meta['devices']} to keep the split)")
    return learner, meta, rows


class _StopOnSignal:
    """SIGINT / SIGTERM ask the loop to stop after the current chunk (a second one stops at once)."""

    def __init__(self):
        self.requested = None
        self.old = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handler(self, signum, frame):
        if self.requested is not None:
            raise KeyboardInterrupt
        self.requested = signum

    def restore(self):
        for s, h in self.old.items():
            signal.signal(s, h)


class Trackers:
    """Where each metrics row goes besides the run directory's files: TensorBoard events
    (``DIR/tb``) and, with ``wandb`` ("offline" or "online"), a Weights & Biases run (files in
    ``DIR/wandb``; one W&B run per run directory, continued on resume; its id is kept in
    ``DIR/wandb/gcil_run_id``).  Offline runs need no network; ``wandb sync`` uploads them."""

    def __init__(self, cfg: Config, out: str, tensorboard: bool, wandb: str | None, wandb_project: str):
        self.tb = self.wb = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            self.tb = SummaryWriter(os.path.join(out, "tb"))
        if wandb:
            try:
                import wandb as wb
            except ImportError:
                raise TrainingError("--wandb needs Weights & Biases: pip install 'gcil-jax[wandb]'") from None
            d = os.path.join(out, "wandb")
            os.makedirs(d, exist_ok=True)
            id_file = os.path.join(d, "gcil_run_id")
            if os.path.exists(id_file):
                with open(id_file) as f:
                    run_id = f.read().strip()
            else:
                import uuid

                run_id = uuid.uuid4().hex[:12]
                with open(id_file, "w") as f:
                    f.write(run_id)
            self.wb = wb.init(project=wandb_project, dir=out, mode=wandb, id=run_id, resume="allow",
                              name=os.path.basename(os.path.abspath(out)), config=dataclasses.asdict(cfg))

    def log(self, cfg: Config, row: dict) -> None:
        step = row["env_steps"] if cfg.uses_env else row["updates"]
        if self.tb is not None:
            for k, v in row.items():
                if k != "iteration":
                    self.tb.add_scalar(k, v, step)
            self.tb.flush()
        if self.wb is not None:
            self.wb.log(dict(row), step=step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
        if self.wb is not None:
            self.wb.finish()


def _log_iteration(cfg: Config, out: str, rows: list[dict], trackers: Trackers, plot: bool) -> None:
    """The newest metrics row to metrics.jsonl/.csv, the trackers and the coverage curve."""
    append_row(out, rows)
    trackers.log(cfg, rows[-1])
    if plot:
        coverage_curve(rows, os.path.join(out, "coverage.png"), title=f"{cfg.env} {cfg.algo}")


def run(cfg: Config, out: str, *, resume: bool = False, max_iters: int | None = None,
        tensorboard: bool = False, wandb: str | None = None, wandb_project: str = "gcil-jax", progress: bool = True,
        log: Callable[[str], None] = functools.partial(print, flush=True),
        plot: bool = True, stop_when: Callable[[dict], bool] | None = None, overwrite: bool = False) -> RunResult:
    """Train ``cfg`` into run directory ``out`` (continuing it when ``resume``).

    ``max_iters`` stops after that many iterations *in total* (for tests and demos of
    resume); the run can be continued later with ``resume=True``.  ``stop_when(row)``, called
    after each iteration's metrics row, stops the run early when it returns True (status
    "stopped"; the iteration's checkpoint is written first).  A fresh run into a directory that
    holds another run's checkpoints is refused unless ``overwrite``, which deletes everything
    that run wrote first (else the new run's saves would collide with the old steps and a later
    resume could load the old run).  While the run writes ``out`` it holds ``out/run.lock``: a
    second writer (or a resume of a live run) is refused.  Each evaluation logs one line; with
    ``progress`` a bar shows the chunks between them.
    """
    cfg.validate()
    sharding.seed_devices(cfg)  # a bad --devices fails before anything is written
    if wandb not in (None, "offline", "online"):
        raise ValueError(f"--wandb {wandb!r}: give offline or online")
    lock = RunLock(out, log)
    try:
        cfg_path = os.path.join(out, "config.json")
        ckpt_dir = os.path.join(out, "checkpoints")
        old_run = os.path.isdir(ckpt_dir) and bool(os.listdir(ckpt_dir))
        if resume and not os.path.exists(cfg_path):
            raise TrainingError(f"cannot resume: {out!r} has no config.json")
        if resume and not ckpt.saved_steps(ckpt_dir):
            raise TrainingError(f"cannot resume: {out!r} holds no checkpoint")
        if not resume and old_run and not overwrite:
            raise TrainingError(f"{out!r} already holds a run (checkpoints/): continue it with --resume {out}, "
                                "replace it with --overwrite, or give another --out")
        trackers = (tensorboard, wandb, wandb_project)
        return _run_locked(cfg, out, resume, max_iters, trackers, progress, log, plot, stop_when, overwrite)
    finally:
        lock.release()


def _run_locked(cfg, out, resume, max_iters, trackers, progress, log, plot, stop_when, overwrite) -> RunResult:
    # the task, the demos (a bad demo file fails here), the learner and the compiled chunk
    # all come before anything in ``out`` is deleted or rewritten
    ckpt_dir = os.path.join(out, "checkpoints")
    env = make_env(cfg)
    check_buffer_fits(cfg, env)
    full_iters = budget.n_iters(cfg, env)
    steps, updates = full_iters * budget.steps_per_iter(cfg, env), budget.total_updates(cfg, env)
    if max(steps, updates) >= 2**31:
        raise TrainingError(f"{steps:,} env steps and {updates:,} updates overflow the 32-bit step counters: lower "
                            "--total-steps or --updates-per-cycle")
    env, demos, fns = build(cfg, env)
    n_iters = full_iters if max_iters is None else min(full_iters, max_iters)

    learner = fns.init(seed_ids(cfg))
    n_dev = len(sharding.seed_devices(cfg))
    meta = {"iteration": 0, "chunk": 0, "elapsed": 0.0}
    rows: list[dict] = []
    mgr = ckpt.manager(ckpt_dir) if resume else None
    try:
        if resume:
            learner, meta, rows = _resume(cfg, out, mgr, learner, n_dev, log)
        if cfg.uses_env:
            b = learner.buffer
            log(f"replay buffer: {b.obs.shape[1]} episodes x {b.obs.shape[2] - 1} steps per seed, "
                f"{rb.nbytes(b) / 2**20:.1f} MiB for {cfg.seeds} seed{'s' if cfg.seeds > 1 else ''}"
                + (f" + {b.obs.shape[0] - cfg.seeds} repeated to fill {n_dev} devices"
                   if b.obs.shape[0] > cfg.seeds else ""))

        t0 = time.perf_counter()
        compiled = fns.chunk.lower(learner).compile()
        log(f"compiled chunk in {time.perf_counter() - t0:.1f} s ({cfg.cycles_per_chunk} cycles x "
            f"{cfg.updates_per_cycle} updates, {cfg.n_envs} envs, {cfg.seeds} seed{'s' if cfg.seeds > 1 else ''} "
            f"on {n_dev} device{'s' if n_dev > 1 else ''})")
        demos_source = cfg.demos
        if not resume:  # a fresh run: only now is an old one (with --overwrite) removed
            if overwrite:  # (not a demos.npz this run trains on)
                own = cfg.demos and os.path.abspath(cfg.demos) == os.path.abspath(os.path.join(out, DEMOS_COPY))
                remove_run_files(out, tuple(n for n in RUN_FILES if not (own and n == DEMOS_COPY)))
            else:  # no run here (else it was refused): only stale metrics of an attempt that saved nothing
                remove_run_files(out, ("metrics.jsonl", "metrics.csv"))
            mgr = ckpt.manager(ckpt_dir)
        with open(os.path.join(out, "config.json"), "w") as f:
            f.write(store_demos(out, cfg, env).to_json())
        write_run_info(out, sharding.seed_devices(cfg), demos_source=demos_source, resume=resume)
        return _loop(cfg, out, fns, compiled, learner, meta, rows, mgr, n_iters, full_iters, n_dev,
                     trackers, progress, log, plot, stop_when)
    finally:
        if mgr is not None:
            try:
                mgr.wait_until_finished()
                mgr.close()
            except Exception:  # noqa: BLE001  (a failed save was reported already)
                pass


def _loop(cfg, out, fns, compiled, learner, meta, rows, mgr, n_iters, full_iters, n_dev, trackers, progress,
          log, plot, stop_when) -> RunResult:
    writer = Trackers(cfg, out, *trackers)

    stop = _StopOnSignal()
    bar = _progress(progress, n_iters * cfg.chunks_per_iter, meta["iteration"] * cfg.chunks_per_iter + meta["chunk"])
    if rows:  # resumed: show the last evaluation until the next one
        bar.iteration(rows[-1]["iteration"], rows[-1])
    status = "done"
    elapsed0 = meta["elapsed"]
    wall0 = time.perf_counter()
    elapsed = lambda: elapsed0 + time.perf_counter() - wall0  # noqa: E731  (across resumes)
    # the newest checkpoint: every saved state is finite (ckpt.save refuses others)
    saved = (meta["iteration"], meta["step"]) if "step" in meta else None

    def save(it, ch, extra):
        nonlocal saved
        try:  # an iteration's step is ranked by its evaluation (the run's best is kept beside the newest)
            ckpt.save(mgr, it * cfg.chunks_per_iter + ch, learner,
                      {"iteration": it, "chunk": ch, "elapsed": elapsed(), "devices": n_dev, "rows": rows, **extra},
                      seeds=cfg.seeds, coverage=rows[-1]["coverage"] if ch == 0 and rows else None)
        except ckpt.NonFiniteState as e:  # ch > 0: iteration it + 1 was in progress
            raise TrainingError(_diverged(out, str(e), it + (ch > 0), saved)) from None
        saved = (it, it * cfg.chunks_per_iter + ch)

    try:
        it, ch = meta["iteration"], meta["chunk"]
        iter_steps0, iter_upd0 = None, None
        iter_times = []
        # a mid-iteration checkpoint's chunk infos come back from JSON as float64: cast them to the
        # chunks' float32 (exact) so the iteration's means match an uninterrupted run's bit for bit
        infos = [{k: _as_f32(np.asarray(v)) for k, v in d.items()} for d in meta.get("infos", [])]
        while it < n_iters:
            if iter_steps0 is None:
                iter_steps0 = int(np.asarray(learner.env_steps)[0])
                iter_upd0 = int(np.asarray(learner.updates)[0])
                iter_t = time.perf_counter()
            learner, info = compiled(learner)
            info = jax.device_get(info)
            bad = [k for k, v in info.items() if not np.all(np.isfinite(v))]
            if bad:
                raise TrainingError(_diverged(out, f"non-finite {', '.join(bad)}", it + 1, saved))
            infos.append(info)
            ch += 1
            bar.advance(learner, info)
            if ch == cfg.chunks_per_iter:
                train_s = time.perf_counter() - iter_t
                it, ch = it + 1, 0
                row = metrics_row(cfg, fns, learner, it, infos)
                env_steps, updates = row["env_steps"], row["updates"]
                row["best_coverage"] = max(r["coverage"] for r in rows + [row])
                row.update(wall_time=round(elapsed(), 3),
                           env_steps_per_s=round((env_steps - iter_steps0) * cfg.seeds / train_s, 1),
                           updates_per_s=round((updates - iter_upd0) * cfg.seeds / train_s, 1),
                           eval_s=row.pop("eval_s"))
                rows.append(row)
                infos = []
                iter_steps0 = None
                iter_times.append(time.perf_counter() - iter_t)
                _log_iteration(cfg, out, rows, writer, plot)
                bar.iteration(it, row)
                log(_evaluation_line(cfg, rows, n_iters, elapsed(), float(np.mean(iter_times)) * (n_iters - it)))
                save(it, 0, {})
                if stop_when is not None and it < n_iters and stop_when(row):
                    status = "stopped"
                    break
            if stop.requested and it < n_iters:
                if ch > 0:  # at ch == 0 the iteration's checkpoint was just written
                    save(it, ch, {"infos": [{k: np.asarray(v).tolist() for k, v in d.items()} for d in infos]})
                status = "interrupted"
                break
        if it >= n_iters and n_iters < full_iters:
            status = "stopped"
    finally:
        bar.close()
        stop.restore()
        writer.close()
    if status == "interrupted":
        log(f"interrupted: checkpoint saved; continue with: gcil-jax train --resume {out}")
    return RunResult(rows=rows, learner=learner, status=status)


def _diverged(out: str, what: str, it: int, saved) -> str:
    where = os.path.join(out, "checkpoints")
    if saved is None:
        return f"{what} at iteration {it}; stopped before any checkpoint was saved (nothing to resume)"
    return (f"{what} at iteration {it}; stopped. The newest checkpoint, iteration {saved[0]} (step {saved[1]} in "
            f"{where}), holds the finite state from before it")


def _evaluation_line(cfg: Config, rows: list[dict], n_iters: int, elapsed: float, eta: float) -> str:
    """One plain line per evaluation: iteration, env steps, updates, coverage (best so far, per
    seed), the iteration's rates, time so far and to go."""
    row = rows[-1]
    best = row["best_coverage"]
    per_seed = ""
    if cfg.seeds > 1:
        per_seed = " (seeds " + " / ".join(f"{row[f'coverage_seed{cfg.seed + i}']:.3f}" for i in range(cfg.seeds)) + ")"
    return (f"iteration {row['iteration']}/{n_iters}: {row['env_steps']:,} env steps, {row['updates']:,} updates, "
            f"coverage {row['coverage']:.3f}{per_seed}, best {best:.3f}; {row['env_steps_per_s']:,.0f} env steps/s, "
            f"{row['updates_per_s']:,.0f} updates/s; {_clock(elapsed)} so far, ETA {_clock(eta)}")


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class _progress:
    """A rich progress bar (or nothing) showing iteration, env steps, coverage, speed."""

    def __init__(self, enabled: bool, total: int, done: int):
        self.p = None
        self.last = {}  # env steps / updates at the previous chunk
        self.done = {"it": 0, "cov": None}  # the last evaluated iteration
        self.t = time.perf_counter()
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.p = Progress(TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                          TimeRemainingColumn(), TextColumn("{task.fields[info]}"))
        self.p.start()
        self.task = self.p.add_task("train", total=total, completed=done, info="")

    def advance(self, learner, info):
        if self.p is None:
            return
        steps = int(np.asarray(learner.env_steps)[0])
        upd = int(np.asarray(learner.updates)[0])
        now = time.perf_counter()
        speed = ""
        if self.last:
            dt = max(now - self.t, 1e-9)
            speed = f" | {(steps - self.last['s']) / dt:,.0f} steps/s {(upd - self.last['u']) / dt:,.0f} upd/s"
        self.last.update(s=steps, u=upd)
        self.t = now
        cov = "not yet evaluated" if self.done["cov"] is None else f"coverage {self.done['cov']:.3f} (it {self.done['it']})"
        self.p.update(self.task, advance=1, info=f"{steps:,} env steps | {cov}{speed}")

    def iteration(self, it, row):
        self.done.update(it=it, cov=row["coverage"])

    def close(self):
        if self.p is not None:
            self.p.stop()


