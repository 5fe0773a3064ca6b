"""Sweeps: a grid of config values x seeds, trained as few compiled programs as its shapes allow.

``gcil-jax sweep --grid 'delta=0.1,0.3 actor_lr=1e-4,1e-3' --seeds 5 --env four_rooms`` makes
the 4 grid points; the values that change no shape (``hyper.PER_ROW``) are per-row values of
one vmapped program, so all 4 x 5 rows train as one compiled chunk split over the devices.
Values that change a shape or a branch (widths, batch, n_envs, the method's switches) put the
points into one program per distinct setting, run one after another.

The sweep directory::

    sweep.json              the grid, the command, every point's resolved config
    NAME/                   one complete run directory per grid point (train --resume, eval,
                            load_policy, render read it alone); NAME is the point's values,
                            e.g. delta=0.1_actor_lr=0.0001
    summary.csv / .md       per point: final coverage mean ± std, IQM with 95% bootstrap CI,
                            best, env steps, status
    sweep.png               the points' curves and their final IQM over the grid

``--resume DIR`` continues every program from its runs' newest common checkpoint; a finished
program is skipped, one that never started starts.
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import os
import shlex
import sys
import time
from typing import Callable

import numpy as np

from gcil_jax import hyper as hp
from gcil_jax.config import FIELDS, Config, flag_name, parse_value
from gcil_jax.rundir import TrainingError, read_rows

SWEEP_FILE = "sweep.json"
FIXED = ("env", "algo", "recipe", "recipe_version", "seed", "seeds", "devices", "demos")  # not grid axes


@dataclasses.dataclass
class Point:
    name: str  # the run directory's name under the sweep directory
    values: dict  # grid field -> value
    cfg: Config


def parse_grid(text: str) -> dict[str, tuple]:
    """``'delta=0.1,0.3 actor_lr=1e-4,1e-3'`` -> ``{"delta": (0.1, 0.3), "actor_lr": (1e-4, 1e-3)}``:
    space-separated ``FIELD=V1,V2,...`` (a config field, ``-`` or ``_``; sizes as ``64x64``),
    each value checked as its flag would be."""
    grid: dict[str, tuple] = {}
    for tok in text.split():
        name, eq, vals = tok.partition("=")
        key = name.strip().lstrip("-").replace("-", "_")
        if not eq or not key:
            raise ValueError(f"--grid {tok!r}: give FIELD=V1,V2,... (e.g. delta=0.1,0.3)")
        if key not in FIELDS:
            import difflib

            near = difflib.get_close_matches(key, list(FIELDS), n=1)
            raise ValueError(f"--grid: no config field {name!r}" + (f" (did you mean {flag_name(near[0])}?)" if near else ""))
        if key in FIXED:
            raise ValueError(f"--grid: {flag_name(key)} cannot be a sweep axis (a sweep is one task, method and "
                             "seed set; give it as a flag, or run one sweep per value)")
        if key in grid:
            raise ValueError(f"--grid names {flag_name(key)} twice")
        f = FIELDS[key]
        parts = [v for v in vals.split(",")]
        if not parts or any(not p.strip() for p in parts):
            raise ValueError(f"--grid {tok!r}: an empty value")
        try:
            values = tuple(parse_value(f, p.strip(), sizes_sep="x") for p in parts)
        except ValueError as e:
            raise ValueError(f"--grid {flag_name(key)}: {e}") from None
        if len(set(values)) < len(values):
            raise ValueError(f"--grid {flag_name(key)} repeats a value")
        grid[key] = values
    if not grid:
        raise ValueError("--grid: give at least one FIELD=V1,V2,...")
    return grid


def shown(v) -> str:
    """A grid value as its point's name writes it."""
    if isinstance(v, bool):
        return "on" if v else "off"
    if v is None:
        return "auto"
    if isinstance(v, tuple):
        return "x".join(map(str, v))
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def make_points(grid: dict[str, tuple], resolve: Callable[[dict], Config]) -> list[Point]:
    """Every combination of the grid's values (the first axis varying slowest), each resolved
    to a config by ``resolve(point_values)``."""
    pts = []
    for combo in itertools.product(*grid.values()):
        values = dict(zip(grid, combo))
        name = "_".join(f"{k}={shown(v)}" for k, v in values.items())
        pts.append(Point(name, values, resolve(values).validate()))
    return pts


def programs(points: list[Point]) -> list[list[Point]]:
    """The points grouped by the program they can share (equal ``hyper.static_key``), in order."""
    groups: dict[Config, list[Point]] = {}
    for p in points:
        groups.setdefault(hp.static_key(p.cfg), []).append(p)
    return list(groups.values())


def _json_value(v):
    return list(v) if isinstance(v, tuple) else v


def write_spec(out: str, grid: dict, points: list[Point], command: str | None = None) -> None:
    os.makedirs(out, exist_ok=True)
    spec = {"grid": {k: [_json_value(x) for x in v] for k, v in grid.items()},
            "command": command or shlex.join(["gcil-jax"] + sys.argv[1:]), "created": time.strftime("%Y-%m-%d %H:%M:%S"),
            "points": [{"name": p.name, "values": {k: _json_value(v) for k, v in p.values.items()},
                        "config": dataclasses.asdict(p.cfg)} for p in points]}
    tmp = os.path.join(out, SWEEP_FILE + ".tmp")
    with open(tmp, "w") as f:
        json.dump(spec, f, indent=2)
    os.replace(tmp, os.path.join(out, SWEEP_FILE))


def read_spec(out: str) -> tuple[dict, list[Point]]:
    """(grid, points) of the sweep in ``out``."""
    path = os.path.join(out, SWEEP_FILE)
    if not os.path.exists(path):
        raise ValueError(f"{out!r} holds no sweep ({SWEEP_FILE} missing)")
    try:
        with open(path) as f:
            spec = json.load(f)
        grid = {k: tuple(tuple(x) if isinstance(x, list) else x for x in v) for k, v in spec["grid"].items()}
        points = [Point(p["name"], {k: tuple(v) if isinstance(v, list) else v for k, v in p["values"].items()},
                        Config.from_dict(p["config"])) for p in spec["points"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path} is not a sweep file ({type(e).__name__}: {e})") from None
    return grid, points


def _finished(p: Point, out: str) -> bool:
    rows = read_rows(os.path.join(out, p.name, "metrics.jsonl"), tolerant=True)
    key = "env_steps" if p.cfg.uses_env else "updates"
    return bool(rows) and rows[-1][key] >= p.cfg.total_steps


def _has_checkpoint(p: Point, out: str) -> bool:
    from gcil_jax.checkpoint import saved_steps

    return bool(saved_steps(os.path.join(out, p.name, "checkpoints")))


def run_sweep(out: str, grid: dict, points: list[Point], *, resume: bool = False, overwrite: bool = False,
              progress: bool = True, log: Callable[[str], None] = print, max_iters: int | None = None,
              command: str | None = None) -> dict:
    """Train every point of the grid into ``out`` (see the module docstring); returns the summary."""
    from gcil_jax import distributed as dist
    from gcil_jax.driver import run_points

    main = dist.is_main()  # in a multi-process run process 0 alone logs and writes
    if not main:
        log = lambda m: None  # noqa: E731
    if not resume and main:
        if os.path.exists(os.path.join(out, SWEEP_FILE)) and not overwrite:
            raise TrainingError(f"{out!r} already holds a sweep: continue it with --resume {out}, replace it with "
                                "--overwrite, or give another --out")
        write_spec(out, grid, points, command)
    groups = programs(points)
    seeds = points[0].cfg.seeds
    log(f"sweep: {len(points)} point{'s' if len(points) > 1 else ''} x {seeds} seed{'s' if seeds > 1 else ''} in "
        f"{len(groups)} program{'s' if len(groups) > 1 else ''} ({', '.join(str(len(g)) for g in groups)} points)")
    status: dict[str, str] = {}
    t0 = time.perf_counter()
    for gi, group in enumerate(groups):
        dirs = [(p.cfg, os.path.join(out, p.name)) for p in group]
        if resume and all(_finished(p, out) and _has_checkpoint(p, out) for p in group):
            log(f"program {gi + 1}/{len(groups)}: finished already")
            status.update({p.name: "done" for p in group})
            continue
        have = [_has_checkpoint(p, out) for p in group]
        again = resume and all(have)
        if resume and any(have) and not all(have):  # stopped during its first checkpoints
            log(f"program {gi + 1}/{len(groups)}: only some of its runs saved a checkpoint; it starts afresh")
        log(f"program {gi + 1}/{len(groups)}: {', '.join(p.name for p in group)}")
        res = run_points(dirs, resume=again, overwrite=overwrite or (resume and any(have)), progress=progress,
                         log=log, max_iters=max_iters, names=[p.name for p in group])
        status.update({p.name: r.status for p, r in zip(group, res)})
        if any(r.status == "interrupted" for r in res):
            log(f"interrupted: checkpoints saved; continue with: gcil-jax sweep --resume {out}")
            break
    log(f"sweep: {time.perf_counter() - t0:.0f} s")
    if not main:
        return {"points": [{"point": p.name, "status": status.get(p.name, "")} for p in points]}
    return summarize(out, grid, points, status)


def summarize(out: str, grid: dict, points: list[Point], status: dict[str, str] | None = None) -> dict:
    """summary.csv / .md / .json and sweep.png from the points' metrics logs."""
    from gcil_jax import stats

    status = status or {}
    table = []
    for p in points:
        rows = read_rows(os.path.join(out, p.name, "metrics.jsonl"), tolerant=True)
        st = status.get(p.name) or ("done" if _finished(p, out) else "partial" if rows else "not started")
        entry = {"point": p.name, **{k: shown(v) for k, v in p.values.items()}, "status": st}
        if rows:
            a = stats.aggregate(stats.final_scores(rows))
            entry.update(seeds=a["n"], env_steps=rows[-1]["env_steps"], final_mean=a["mean"], final_std=a["std"],
                         iqm=a["iqm"], iqm_lo=a["iqm_lo"], iqm_hi=a["iqm_hi"],
                         best=max(r["coverage"] for r in rows), wall_s=rows[-1].get("wall_time"))
        table.append(entry)
    cols = ["point", *grid, "status", "seeds", "env_steps", "final_mean", "final_std", "iqm", "iqm_lo", "iqm_hi",
            "best", "wall_s"]
    with open(os.path.join(out, "summary.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for e in table:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in e.items()})
    axes = "; ".join(flag_name(k) + " in {" + ", ".join(shown(x) for x in v) + "}" for k, v in grid.items())
    lines = [f"# Sweep: {axes}",
             "", f"{points[0].cfg.env}, {points[0].cfg.algo}, recipe {points[0].cfg.recipe}; final = each seed's "
             "coverage averaged over its last two evaluations; IQM: interquartile mean over seeds with a 95% "
             "stratified-bootstrap interval (rliable).", "",
             f"| {' | '.join(flag_name(k) for k in grid)} | seeds | env steps | final mean ± std | IQM [95% CI] | best | status |",
             "|" + "---|" * (len(grid) + 6)]
    for e in table:
        vals = " | ".join(e[k] for k in grid)
        if "iqm" in e:
            lines.append(f"| {vals} | {e['seeds']} | {e['env_steps']:,} | {e['final_mean']:.3f} ± {e['final_std']:.3f} | "
                         f"{e['iqm']:.3f} [{e['iqm_lo']:.3f}, {e['iqm_hi']:.3f}] | {e['best']:.3f} | {e['status']} |")
        else:
            lines.append(f"| {vals} | | | | | | {e['status']} |")
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    summary = {"points": table}
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    if any("iqm" in e for e in table):
        plot(out, grid, points, table)
    return summary


def plot(out: str, grid: dict, points: list[Point], table: list[dict]) -> str:
    """sweep.png: every point's mean coverage curve, and the final IQM (95% CI) over the grid:
    against the value for one numeric axis, a heat map for two, bars otherwise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5))
    for p in points:
        rows = read_rows(os.path.join(out, p.name, "metrics.jsonl"), tolerant=True)
        if rows:
            ax.plot([r["env_steps"] or r["updates"] for r in rows], [r["coverage"] for r in rows], lw=1.5, marker="o", ms=3, label=p.name)
    ax.set(xlabel="env steps", ylabel="coverage (mean over seeds)", ylim=(0, 1), title="curves")
    ax.legend(fontsize=7)
    done = [e for e in table if "iqm" in e]
    keys = list(grid)
    numeric = len(keys) == 1 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in grid[keys[0]])
    if numeric:
        by = {e["point"]: e for e in done}
        xs = [p.values[keys[0]] for p in points if p.name in by]
        es = [by[p.name] for p in points if p.name in by]
        y = np.array([e["iqm"] for e in es])
        bx.errorbar(xs, y, yerr=[y - [e["iqm_lo"] for e in es], [e["iqm_hi"] for e in es] - y], marker="o", capsize=4)
        if min(xs) > 0 and max(xs) / min(xs) >= 10:
            bx.set_xscale("log")
        bx.set(xlabel=flag_name(keys[0]), ylabel="final coverage IQM (95% CI)", ylim=(0, 1))
    elif len(keys) == 2:
        a, b = grid[keys[0]], grid[keys[1]]
        z = np.full((len(a), len(b)), np.nan)
        for p in points:
            e = next((e for e in done if e["point"] == p.name), None)
            if e is not None:
                z[a.index(p.values[keys[0]]), b.index(p.values[keys[1]])] = e["iqm"]
        im = bx.imshow(z, vmin=0, vmax=1, cmap="viridis", aspect="auto")
        bx.set_xticks(range(len(b)), [shown(v) for v in b])
        bx.set_yticks(range(len(a)), [shown(v) for v in a])
        bx.set(xlabel=flag_name(keys[1]), ylabel=flag_name(keys[0]))
        for i in range(len(a)):
            for j in range(len(b)):
                if not np.isnan(z[i, j]):
                    bx.text(j, i, f"{z[i, j]:.2f}", ha="center", va="center", color="w" if z[i, j] < 0.6 else "k")
        fig.colorbar(im, ax=bx, label="final coverage IQM")
    else:
        y = np.array([e["iqm"] for e in done])
        bx.barh(range(len(done)), y, xerr=[y - [e["iqm_lo"] for e in done], [e["iqm_hi"] for e in done] - y], capsize=3)
        bx.set_yticks(range(len(done)), [e["point"] for e in done], fontsize=7)
        bx.set(xlabel="final coverage IQM (95% CI)", xlim=(0, 1))
    bx.set_title("final coverage over the grid")
    fig.tight_layout()
    path = os.path.join(out, "sweep.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

