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
import jax.numpy as jnp
import numpy as np

from gcil_jax import aot
from gcil_jax import buffer as rb
from gcil_jax import checkpoint as ckpt
from gcil_jax import distributed as dist
from gcil_jax import hyper as hp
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
    row axis is padded to a multiple of the devices it was split over (see
    ``sharding.padded_seeds``), so with ``cfg.seeds`` not divisible by them its rows past
    ``cfg.seeds`` are copies of the last seed; slice ``[: cfg.seeds]`` for the real seeds.
    Checkpoints store only the real seeds.  In a sweep (:func:`run_points`) every point's
    result shares the program's learner; the point's rows start at ``start``."""

    rows: list[dict]
    learner: object
    status: str  # "done" | "interrupted" | "stopped" | "diverged" (a sweep point that went non-finite)
    start: int = 0


@dataclasses.dataclass
class Track:
    """One run directory a program writes: a config's rows ``[start, start + cfg.seeds)`` of
    the program's learner (a single run is one track of every row)."""

    cfg: Config
    out: str
    start: int = 0
    name: str = ""  # how log lines name it (sweeps)
    rows: list = dataclasses.field(default_factory=list)
    mgr: object = None
    writer: object = None
    saved: tuple | None = None  # (iteration, step) of its newest checkpoint
    diverged: str | None = None

    def part(self, tree):
        return jax.tree.map(lambda x: x[self.start:self.start + self.cfg.seeds], tree)


def _as_f32(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float32) if np.issubdtype(a.dtype, np.floating) else a


def evaluate_rows(fns, learner) -> tuple[dict, float]:
    """The evaluation metrics of every real row (NumPy) and the evaluation's wall time."""
    te = time.perf_counter()
    metrics = dist.gather(fns.evaluate_metrics(learner))
    return metrics, time.perf_counter() - te


def metrics_row(cfg: Config, metrics: dict, learner, it: int, infos: list[dict], eval_s: float) -> dict:
    """Iteration ``it``'s metrics row of one run: evaluation per seed and mean (coverage and the
    task's companions: Block Pusher's goal_coverage, Pick & Place's coverage_50) from
    ``metrics`` (that run's rows), the mean of the iteration's chunk infos, and the
    evaluation's wall time."""
    row = {"iteration": it, "env_steps": dist.first(learner.env_steps),
           "updates": dist.first(learner.updates), "coverage": float(metrics["coverage"].mean())}
    row.update({f"coverage_seed{cfg.seed + i}": float(c) for i, c in enumerate(metrics["coverage"])})
    for name, vals in metrics.items():
        if name != "coverage":
            row[name] = float(vals.mean())
            row.update({f"{name}_seed{cfg.seed + i}": float(c) for i, c in enumerate(vals)})
    row.update({k: float(np.mean([np.mean(x[k]) for x in infos])) for k in infos[0]})
    row["eval_s"] = round(eval_s, 3)
    return row


def _resume(tr: Track, template, n_dev: int, log, step: int | None = None):
    """The learner rows, checkpoint meta and metrics rows run ``tr`` continues from: the newest
    intact checkpoint (damaged newer steps are moved to ``damaged_checkpoints/``), or ``step``;
    the metrics log is cut back to that checkpoint's iteration (or rebuilt from the rows it
    carries)."""
    out, mgr = tr.out, tr.mgr
    if step is None:
        learner, meta, step, damaged = ckpt.restore_intact(mgr, template, seeds=tr.cfg.seeds, log=log)
    else:
        if step not in mgr.all_steps():
            raise TrainingError(f"cannot resume {out!r} at step {step}, where the other runs of its program "
                                f"stand: it keeps only steps {', '.join(map(str, mgr.all_steps()))}")
        (learner, meta), damaged = ckpt.restore(mgr, template, step, seeds=tr.cfg.seeds), []
    meta["step"] = step
    if damaged and dist.is_main():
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
    if dist.is_main():
        write_rows(out, rows)
    log(f"resumed {out} at iteration {meta['iteration']} chunk {meta['chunk']} "
        f"({dist.first(learner.env_steps)} env steps)")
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


def _log_iteration(tr: Track, plot: bool) -> None:
    """The newest metrics row to metrics.jsonl/.csv, the trackers and the coverage curve."""
    append_row(tr.out, tr.rows)
    tr.writer.log(tr.cfg, tr.rows[-1])
    if plot:
        coverage_curve(tr.rows, os.path.join(tr.out, "coverage.png"), title=f"{tr.cfg.env} {tr.cfg.algo}"
                       + (f" {tr.name}" if tr.name else ""))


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
    return run_points([(cfg, out)], resume=resume, max_iters=max_iters, tensorboard=tensorboard, wandb=wandb,
                      wandb_project=wandb_project, progress=progress, log=log, plot=plot, stop_when=stop_when,
                      overwrite=overwrite)[0]


def run_points(points: list[tuple[Config, str]], *, resume: bool = False, max_iters: int | None = None,
               tensorboard: bool = False, wandb: str | None = None, wandb_project: str = "gcil-jax",
               progress: bool = True, log: Callable[[str], None] = functools.partial(print, flush=True),
               plot: bool = True, stop_when: Callable[[dict], bool] | None = None, overwrite: bool = False,
               names: list[str] | None = None) -> list[RunResult]:
    """Train several configs that share one program (equal ``hyper.static_key``; per-row
    values may differ) as one compiled, vmapped program, each into its own run directory, as
    :func:`run` trains one: every directory is a complete run (config, metrics, checkpoints of
    its own rows) that ``eval``, ``load_policy`` or a later ``train --resume`` read alone.
    ``resume`` continues all of them (from the newest step every one of them holds).  A point
    whose numbers go non-finite stops being written (status "diverged", its last checkpoint
    kept) while the others go on; with one point that is an error, as in :func:`run`.
    ``stop_when(row)`` stops when it holds for every point's newest row."""
    if not points:
        raise ValueError("no configs to train")
    cfgs = [c.validate() for c, _ in points]
    keys = {hp.static_key(dataclasses.replace(c, seed=0)) for c in cfgs}
    if len(keys) > 1:
        raise ValueError("the configs of one program may differ only in per-row values (hyper.PER_ROW): "
                         "group the others into programs of their own")
    outs = [os.path.abspath(o) for _, o in points]
    if len(set(outs)) < len(outs):
        raise ValueError("two configs of one program write the same run directory")
    prog = hp.program_config(cfgs, sum(c.seeds for c in cfgs))
    sharding.seed_devices(prog)  # a bad --devices fails before anything is written
    if wandb not in (None, "offline", "online"):
        raise ValueError(f"--wandb {wandb!r}: give offline or online")
    if not dist.is_main():  # in a multi-process run process 0 alone logs and writes the run directories
        log, progress, plot, tensorboard, wandb = (lambda m: None), False, False, False, None
    names = names or [""] * len(points)
    starts = np.cumsum([0] + [c.seeds for c in cfgs])[:-1]
    tracks = [Track(c, o, int(s), n) for (c, o), s, n in zip(points, starts, names)]
    locks = []
    try:
        for tr in tracks:
            if dist.is_main():
                locks.append(RunLock(tr.out, log))
            cfg_path = os.path.join(tr.out, "config.json")
            ckpt_dir = os.path.join(tr.out, "checkpoints")
            old_run = os.path.isdir(ckpt_dir) and bool(os.listdir(ckpt_dir))
            if resume and not os.path.exists(cfg_path):
                raise TrainingError(f"cannot resume: {tr.out!r} has no config.json")
            if resume and not ckpt.saved_steps(ckpt_dir):
                raise TrainingError(f"cannot resume: {tr.out!r} holds no checkpoint")
            if not resume and old_run and not overwrite:
                raise TrainingError(f"{tr.out!r} already holds a run (checkpoints/): continue it with --resume "
                                    f"{tr.out}, replace it with --overwrite, or give another --out")
        trackers = (tensorboard, wandb, wandb_project)
        return _run_locked(prog, tracks, resume, max_iters, trackers, progress, log, plot, stop_when, overwrite)
    finally:
        for lock in locks:
            lock.release()


def _run_locked(prog, tracks, resume, max_iters, trackers, progress, log, plot, stop_when, overwrite):
    # the task, the demos (a bad demo file fails here), the learner and the compiled chunk
    # all come before anything in a run directory is deleted or rewritten
    env = make_env(prog)
    check_buffer_fits(prog, env)
    full_iters = budget.n_iters(prog, env)
    steps, updates = full_iters * budget.steps_per_iter(prog, env), budget.total_updates(prog, env)
    if max(steps, updates) >= 2**31:
        raise TrainingError(f"{steps:,} env steps and {updates:,} updates overflow the 32-bit step counters: lower "
                            "--total-steps or --updates-per-cycle")
    rows_h = [hp.resolve(tr.cfg, env) for tr in tracks for _ in range(tr.cfg.seeds)]
    env, demos, fns = build(prog, env, rows=rows_h)
    n_iters = full_iters if max_iters is None else min(full_iters, max_iters)

    learner = fns.init(jnp.concatenate([seed_ids(tr.cfg) for tr in tracks]))
    n_dev = len(sharding.seed_devices(prog))
    meta = {"iteration": 0, "chunk": 0, "elapsed": 0.0}
    try:
        if resume:
            for tr in tracks:
                tr.mgr = ckpt.manager(os.path.join(tr.out, "checkpoints"))
            learner, meta = _resume_all(tracks, learner, n_dev, log)
        if prog.uses_env:
            b = learner.buffer
            what = f"{prog.seeds} seed{'s' if prog.seeds > 1 else ''}" if len(tracks) == 1 else \
                f"{prog.seeds} rows ({len(tracks)} configs x seeds)"
            log(f"replay buffer: {b.obs.shape[1]} episodes x {b.obs.shape[2] - 1} steps per seed, "
                f"{rb.nbytes(b) / 2**20:.1f} MiB for {what}"
                + (f" + {b.obs.shape[0] - prog.seeds} repeated to fill {n_dev} devices"
                   if b.obs.shape[0] > prog.seeds else "")
                + "; " + buffer_fill_note(b.obs.shape[1], env.horizon, steps))

        t0 = time.perf_counter()
        compiled, how = aot.chunk(fns, prog, learner, demos, log)
        what = f"{prog.seeds} seed{'s' if prog.seeds > 1 else ''}" if len(tracks) == 1 else \
            f"{len(tracks)} configs x {tracks[0].cfg.seeds} seeds"
        log(f"compiled chunk in {time.perf_counter() - t0:.1f} s{' (exported program loaded)' if how == 'loaded' else ''} "
            f"({prog.cycles_per_chunk} cycles x "
            f"{prog.updates_per_cycle} updates, {prog.n_envs} envs, {what} on {n_dev} device{'s' if n_dev > 1 else ''})")
        for tr in tracks if dist.is_main() else ():
            cfg, out = tr.cfg, tr.out
            demos_source = cfg.demos
            if not resume:  # a fresh run: only now is an old one (with --overwrite) removed
                if overwrite:  # (not a demos.npz this run trains on)
                    own = cfg.demos and os.path.abspath(cfg.demos) == os.path.abspath(os.path.join(out, DEMOS_COPY))
                    remove_run_files(out, tuple(n for n in RUN_FILES if not (own and n == DEMOS_COPY)))
                else:  # no run here (else it was refused): only stale metrics of an attempt that saved nothing
                    remove_run_files(out, ("metrics.jsonl", "metrics.csv"))
                tr.mgr = ckpt.manager(os.path.join(out, "checkpoints"))
            with open(os.path.join(out, "config.json"), "w") as f:
                f.write(store_demos(out, cfg, env).to_json())
            write_run_info(out, sharding.seed_devices(prog), demos_source=demos_source, resume=resume)
        return _loop(prog, tracks, fns, compiled, learner, meta, n_iters, full_iters, n_dev,
                     trackers, progress, log, plot, stop_when)
    finally:
        for tr in tracks:
            if tr.mgr is not None:
                try:
                    tr.mgr.wait_until_finished()
                    tr.mgr.close()
                except Exception:  # noqa: BLE001  (a failed save was reported already)
                    pass


def buffer_fill_note(episodes: int, horizon: int, steps: int) -> str:
    """When a ring buffer of ``episodes`` slots fills in a run of ``steps`` env steps (per env,
    one slot per ``horizon`` steps): after that every new episode replaces the oldest."""
    fills = episodes * horizon
    if fills >= steps:
        return "never full in this run"
    return f"full at {fills:,} of the run's {steps:,} env steps, then the oldest episodes go"


def _resume_all(tracks: list[Track], learner, n_dev: int, log):
    """Every track's rows restored into the program's learner, all at one step: the newest
    intact one of each, or where they differ (a stop between their saves) the oldest of those."""
    # one run restores into the whole (padded) learner: the checkpoint's restore repeats the last
    # seed to fill the devices, as a fresh run does; a sweep's tracks restore their own rows
    single = len(tracks) == 1
    parts, metas = [], []
    for tr in tracks:
        part, meta, tr.rows = _resume(tr, learner if single else tr.part(learner), n_dev, log)
        parts.append(part)
        metas.append(meta)
    step = min(m["step"] for m in metas)
    for i, tr in enumerate(tracks):
        if metas[i]["step"] != step:
            log(f"note: {tr.out} continues from step {step}, where the other runs of its program stand")
            parts[i], metas[i], tr.rows = _resume(tr, tr.part(learner), n_dev, log, step=step)
    for tr, m in zip(tracks, metas):
        tr.saved = (m["iteration"], m["step"])
    if single:
        return parts[0], metas[0]
    # a mid-iteration checkpoint's chunk infos: each track's holds its own rows', put side by side
    infos = [{k: np.concatenate([np.asarray(m["infos"][i][k]) for m in metas]) for k in metas[0]["infos"][i]}
             for i in range(len(metas[0].get("infos", [])))]
    # the real rows of every track, then the last repeated to fill the devices (as a fresh run does)
    pad = sharding.SeedSplit(dataclasses.replace(tracks[0].cfg, seeds=sum(t.cfg.seeds for t in tracks),
                                                 devices=tracks[0].cfg.devices))
    whole = pad.pad(jax.tree.map(lambda *xs: np.concatenate(xs), *[dist.gather(p) for p in parts]))
    restored = jax.tree.map(lambda t, x: dist.put(x, t.sharding), learner, whole)
    return restored, {**metas[0], "infos": infos}


def _loop(prog, tracks, fns, compiled, learner, meta, n_iters, full_iters, n_dev, trackers, progress,
          log, plot, stop_when) -> list[RunResult]:
    for tr in tracks:
        tr.writer = Trackers(tr.cfg, tr.out, *trackers)
    single = len(tracks) == 1
    stop = _StopOnSignal()
    bar = _progress(progress, n_iters * prog.chunks_per_iter, meta["iteration"] * prog.chunks_per_iter + meta["chunk"])
    if tracks[0].rows:  # resumed: show the last evaluation until the next one
        bar.iteration(tracks[0].rows[-1]["iteration"], tracks[0].rows[-1])
    status = "done"
    elapsed0 = meta["elapsed"]
    wall0 = time.perf_counter()
    elapsed = lambda: elapsed0 + time.perf_counter() - wall0  # noqa: E731  (across resumes)

    def diverge(tr, what, it):
        """A track went non-finite: a single run stops with an error; a sweep point stops being written."""
        msg = _diverged(tr.out, what, it, tr.saved)
        if single:
            raise TrainingError(msg)
        tr.diverged = msg
        log(f"[{tr.name}] {msg}; the program's other runs go on")

    def save(it, ch, extra):
        host = dist.gather(learner)  # once for every track (each saves its own rows); process 0 writes
        for tr in live():
            try:  # an iteration's step is ranked by its evaluation (the run's best is kept beside the newest)
                ckpt.check_finite(tr.part(host))  # on every process: all stop a diverged track alike
                if not dist.is_main():
                    continue
                own = {"infos": [{k: np.asarray(v)[tr.start:tr.start + tr.cfg.seeds].tolist() for k, v in d.items()}
                                 for d in extra["infos"]]} if "infos" in extra else {}
                ckpt.save(tr.mgr, it * prog.chunks_per_iter + ch, tr.part(host),
                          {"iteration": it, "chunk": ch, "elapsed": elapsed(), "devices": n_dev, "rows": tr.rows,
                           **own},
                          coverage=tr.rows[-1]["coverage"] if ch == 0 and tr.rows else None)
            except ckpt.NonFiniteState as e:  # ch > 0: iteration it + 1 was in progress
                diverge(tr, str(e), it + (ch > 0))
                continue
            tr.saved = (it, it * prog.chunks_per_iter + ch)

    live = lambda: [t for t in tracks if t.diverged is None]  # noqa: E731
    try:
        it, ch = meta["iteration"], meta["chunk"]
        iter_steps0, iter_upd0 = None, None
        iter_times = []
        # a mid-iteration checkpoint's chunk infos come back from JSON as float64: cast them to the
        # chunks' float32 (exact) so the iteration's means match an uninterrupted run's bit for bit
        infos = [{k: _as_f32(np.asarray(v)) for k, v in d.items()} for d in meta.get("infos", [])]
        while it < n_iters:
            if iter_steps0 is None:
                iter_steps0 = dist.first(learner.env_steps)
                iter_upd0 = dist.first(learner.updates)
                iter_t = time.perf_counter()
            learner, info = compiled(learner, fns.hyper)
            info = dist.gather(info)
            for tr in live():
                bad = [k for k, v in info.items() if not np.all(np.isfinite(tr.part(v)))]
                if bad:
                    diverge(tr, f"non-finite {', '.join(bad)}", it + 1)
            if not live():
                raise TrainingError("every run of this program went non-finite: " + "; ".join(
                    f"{t.name}: {t.diverged}" for t in tracks))
            infos.append(info)
            ch += 1
            bar.advance(learner, info)
            if ch == prog.chunks_per_iter:
                train_s = time.perf_counter() - iter_t
                it, ch = it + 1, 0
                metrics, eval_s = evaluate_rows(fns, learner)
                for tr in live():
                    row = metrics_row(tr.cfg, tr.part(metrics), learner, it, [tr.part(d) for d in infos], eval_s)
                    env_steps, updates = row["env_steps"], row["updates"]
                    row["best_coverage"] = max(r["coverage"] for r in tr.rows + [row])
                    # the rates are the program's (every row it trains)
                    row.update(wall_time=round(elapsed(), 3),
                               env_steps_per_s=round((env_steps - iter_steps0) * prog.seeds / train_s, 1),
                               updates_per_s=round((updates - iter_upd0) * prog.seeds / train_s, 1),
                               eval_s=row.pop("eval_s"))
                    tr.rows.append(row)
                    if dist.is_main():
                        _log_iteration(tr, plot)
                infos = []
                iter_steps0 = None
                iter_times.append(time.perf_counter() - iter_t)
                eta = float(np.mean(iter_times)) * (n_iters - it)
                if live():
                    bar.iteration(it, live()[0].rows[-1])
                for tr in live():
                    log(("" if single else f"[{tr.name}] ") + _evaluation_line(tr.cfg, tr.rows, n_iters, elapsed(), eta))
                save(it, 0, {})
                if dist.agree(stop_when is not None and it < n_iters and bool(live())
                              and all(stop_when(tr.rows[-1]) for tr in live())):
                    status = "stopped"
                    break
            if dist.agree(stop.requested is not None) and it < n_iters:  # process 0's Ctrl-C stops every process
                if ch > 0:  # at ch == 0 the iteration's checkpoint was just written
                    save(it, ch, {"infos": infos})
                status = "interrupted"
                break
        if it >= n_iters and n_iters < full_iters:
            status = "stopped"
    finally:
        bar.close()
        stop.restore()
        for tr in tracks:
            if tr.writer is not None:
                tr.writer.close()
    if status == "interrupted":
        where = tracks[0].out if single else "each run directory"
        log(f"interrupted: checkpoint saved; continue with: gcil-jax train --resume {where}" if single else
            f"interrupted: checkpoints saved in {where}")
    return [RunResult(rows=tr.rows, learner=learner, status="diverged" if tr.diverged else status, start=tr.start)
            for tr in tracks]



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
        steps = dist.first(learner.env_steps)
        upd = dist.first(learner.updates)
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


