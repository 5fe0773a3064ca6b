"""Compare methods (or any config variants) on one task: mean and one std over vmapped
seeds, against env steps, policy updates and wall-clock seconds, with the authors' logged
curves where they exist.

    gcil-jax compare --out results/fig3 --seeds 3 --total-steps 600000 \\
        goalgail:algo=goalgail her:algo=her gail:algo=gail

    # Block Pusher on its tuned recipe (--env picks the task, --recipe one of its recipes;
    # each variant gets the recipe's settings for its method)
    gcil-jax compare --env block_pusher --recipe tuned --seeds 3 \\
        --total-steps 650000 --out results/block_pusher_3seeds \\
        goalgail:algo=goalgail gail:algo=gail her:algo=her

Each positional argument is ``LABEL:key=value,key=value`` (Config fields).  Writes
``runs/LABEL/`` (full run directories), ``curves.csv`` and ``curves.png``.
"""
from __future__ import annotations

import csv
import dataclasses
import glob
import json
import os
import re
import time

import numpy as np

from gcil_jax.config import Config, parse_value
from gcil_jax.methods import METHODS

REF_DIR = os.path.join(os.path.dirname(__file__), "reference")


# The authors' logged runs per task: folder under experiments/reference, env steps per outer
# iteration, and whether the logged success is a best-so-far (their Pick & Place script logged
# the best evaluation so far, one iteration late; README there).
REF_TASKS = {"four_rooms": ("fourroom", 75_000, False), "fetch_pick_and_place": ("fetchpnp", 25_000, True)}


def reference_curves(env: str = "four_rooms") -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Authors' curves: mode -> (env steps, mean, std) over their seeds."""
    if env not in REF_TASKS:
        return {}
    folder, per_iter, _ = REF_TASKS[env]
    runs: dict[str, list[list[float]]] = {}
    for d in sorted(glob.glob(os.path.join(REF_DIR, folder, "*"))):
        with open(os.path.join(d, "variant.json")) as f:
            mode = json.load(f)["mode"]
        with open(os.path.join(d, "progress.csv")) as f:
            runs.setdefault(mode, []).append([float(r["Outer_Success"]) for r in csv.DictReader(f)])
    out = {}
    for mode, rs in runs.items():
        n = min(len(r) for r in rs)
        a = np.array([r[:n] for r in rs])
        out[mode] = (np.arange(n) * per_iter, a.mean(0), a.std(0))
    return out


def parse_variant(spec: str) -> tuple[str, dict]:
    label, _, rest = spec.partition(":")
    if not label.strip() or os.sep in label or label in (".", ".."):
        raise ValueError(f"variant {spec!r}: give it a label (LABEL:key=value,...), a plain name for its run folder")
    fields = {f.name: f for f in dataclasses.fields(Config)}
    kw = {}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        if k not in fields:
            raise ValueError(f"unknown config field {k!r} in {spec!r}")
        if k in ("env", "recipe", "recipe_version", "seeds", "total_steps"):
            raise ValueError(f"{k!r} in {spec!r}: give it once for all variants (--{k.replace('_', '-')})")
        try:
            kw[k] = parse_value(fields[k], v, sizes_sep="/")
        except ValueError as e:
            if str(e).startswith("expected"):  # not a value of the field's kind
                raise ValueError(f"{k}={v!r} in {spec!r} is not a valid {fields[k].type}: {e}") from None
            raise ValueError(f"variant {label!r}: {e}") from None  # outside the field's choices or range
    return label, kw


def variant_configs(specs: list[str], base: Config) -> list[tuple[str, Config]]:
    """Every ``LABEL:key=value,...`` as a validated config: ``base``'s recipe for the variant's
    method with ``base``'s seeds and budget, then the variant's fields (ValueError otherwise)."""
    from gcil_jax import recipes
    from gcil_jax.config import foreign_options

    out = []
    for spec in specs:
        label, kw = parse_variant(spec)
        try:
            budget = dict(seeds=base.seeds, total_steps=base.total_steps)
            foreign = foreign_options(base.env, kw)
            if foreign:
                raise ValueError("; ".join(foreign))
            out.append((label, recipes.resolve(base.env, base.recipe, (budget, kw))))
        except (TypeError, ValueError) as e:
            raise ValueError(f"variant {label!r}: {e}") from None
    return out


def run_variants(variants: list[tuple[str, Config]], out: str) -> dict[str, list[dict]]:
    """Train the variants, those that differ only in per-row values (``hyper.PER_ROW``) together
    as one program (as ``gcil-jax sweep`` does); rows in the variants' order."""
    from gcil_jax import hyper as hp
    from gcil_jax.driver import run_points

    groups: dict = {}
    for label, cfg in variants:
        groups.setdefault(hp.static_key(cfg), []).append((label, cfg))
    results = {}
    for group in groups.values():
        t0 = time.perf_counter()
        res = run_points([(cfg, os.path.join(out, "runs", label)) for label, cfg in group], progress=False, plot=True,
                         log=lambda s: None, overwrite=True, names=[label for label, _ in group])
        together = f" (one program: {', '.join(label for label, _ in group)})" if len(group) > 1 else ""
        for (label, _), r in zip(group, res):
            print(f"{label}: {time.perf_counter() - t0:.0f} s{together}, final coverage {r.rows[-1]['coverage']:.3f}",
                  flush=True)
            results[label] = r.rows
    return {label: results[label] for label, _ in variants}


# Metrics some tasks log beside coverage (gcil_jax.train.evaluate_metrics): a column of
# curves.csv each, and a dash-dot line in the figure over the rows that logged it.
SECOND_METRICS = ("goal_coverage", "coverage_50")  # block pusher; pick and place (always columns)


def _seed_coverages(row: dict) -> list[float]:
    seeds = sorted((int(k[len("coverage_seed"):]), v) for k, v in row.items() if k.startswith("coverage_seed"))
    return [v for _, v in seeds]


def pool_runs(a: list[dict], b: list[dict]) -> list[dict]:
    """Rows of two runs of one variant (seeds run separately) as one run with both runs' seeds.

    Per-seed coverages are renumbered after ``a``'s; other metrics become the mean of the two runs
    weighted by their seed counts (absent where either run lacks them).  Kept to the shorter run;
    the runs must have evaluated at the same env steps."""
    out = []
    for ra, rb in zip(a, b):
        if ra["env_steps"] != rb["env_steps"]:
            raise ValueError(f"it evaluated at {rb['env_steps']} env steps where the first run of this label "
                             f"evaluated at {ra['env_steps']}; only runs on the same schedule pool")
        sa, sb = _seed_coverages(ra), _seed_coverages(rb)
        na, nb = len(sa), len(sb)
        r = {k: v for k, v in ra.items() if not k.startswith("coverage_seed")}
        for k, v in ra.items():
            if k.startswith("coverage_seed") or k in ("iteration", "env_steps", "updates", "wall_time"):
                continue
            if isinstance(v, (int, float)) and isinstance(rb.get(k), (int, float)):
                r[k] = (v * na + rb[k] * nb) / (na + nb)
            else:
                r.pop(k)
        r["wall_time"] = max(ra["wall_time"], rb["wall_time"])
        r.update({f"coverage_seed{i}": v for i, v in enumerate(sa + sb)})
        out.append(r)
    return out


def second_metrics(results: dict[str, list[dict]]) -> list[str]:
    """The columns: SECOND_METRICS, then any other ``coverage_<steps>`` a run logged."""
    seen = {k for rows in results.values() for r in rows for k in r if re.fullmatch(r"coverage_\d+", k)}
    return [*SECOND_METRICS, *sorted(seen - set(SECOND_METRICS))]


def _metric_label(name: str) -> str:
    if name == "goal_coverage":
        return "whole goal within the threshold"
    return f"success within the authors' {name.split('_')[1]} evaluation steps"


AXES = (("env_steps", "env steps"), ("updates", "policy updates"), ("wall_time", "wall-clock seconds (training and evaluation)"))


def _x(row: dict, key: str) -> float:
    """A row's position on axis ``key`` (a run without env steps, BC, sits at its updates)."""
    return float((row[key] or row["updates"]) if key == "env_steps" else row[key])


def write(results: dict[str, list[dict]], out: str, title: str, env: str = "four_rooms",
          reference: bool = True, recipes: dict[str, str] | None = None) -> None:
    """``curves.csv`` and ``curves.png``: coverage (mean and one std over seeds) against env
    steps, against policy updates and against wall-clock seconds, one panel each, so that
    recipes trading samples for updates are read on every axis.  ``recipes`` names each
    label's recipe in the legend.  The authors' logged curves are drawn on the env-step
    axis and, at their schedule's updates per env step (the ``paper`` recipe), on the
    updates axis; their logs hold no wall-clock."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(os.path.join(out, "curves.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["label", "iteration", "env_steps", "updates", "wall_time", "coverage_mean", "coverage_std",
                    "coverage_per_seed", *(f"{name}_mean" for name in second_metrics(results))])
        for label, rows in results.items():
            for r in rows:
                cov = _seed_coverages(r)
                w.writerow([label, r["iteration"], r["env_steps"], r["updates"], r["wall_time"],
                            f"{np.mean(cov):.4f}", f"{np.std(cov):.4f}", " ".join(f"{c:.4f}" for c in cov),
                            *("" if r.get(name) is None else f"{r[name]:.4f}" for name in second_metrics(results))])
    fig, axes = plt.subplots(1, len(AXES), figsize=(15, 4.5), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    refs = reference_curves(env) if reference else {}
    recipes = recipes or {}
    drawn: set = set()  # each logged curve once (labels of one method share it), over the widest curve's range
    xmax = {key: max(max(_x(r, key) for r in rows) for rows in results.values() if rows) for key, _ in AXES}
    for i, (label, rows) in enumerate(results.items()):
        c = colors[i % len(colors)]
        cov = np.array([_seed_coverages(r) for r in rows])
        m, s = cov.mean(1), cov.std(1)
        name = f"{label}{f' [{recipes[label]}]' if recipes.get(label) else ''}"
        method = METHODS.get(label) or METHODS.get(label.split("_")[0])  # labels like goalgail_ssg
        for j, (ax, (key, _)) in enumerate(zip(axes, AXES)):
            x = np.array([_x(r, key) for r in rows], float)
            lab = (lambda t: t) if j == 0 else (lambda t: None)  # noqa: E731  (one legend entry per curve)
            ax.plot(x, m, color=c, lw=2, label=lab(f"{name} ({cov.shape[1]} seed{'s' if cov.shape[1] != 1 else ''})"))
            ax.fill_between(x, m - s, m + s, color=c, alpha=0.2)
            for metric in second_metrics(results):
                has = np.array([metric in r for r in rows])  # a resumed older run logs it from some row on
                if has.any():
                    ax.plot(x[has], [r[metric] for r in rows if metric in r], color=c, lw=1, ls="-.",
                            label=lab(f"{label}: {_metric_label(metric)}"))
            if key == "wall_time" or method is None or method.authors_log not in refs:
                continue
            best = REF_TASKS[env][2]
            if (method.authors_log, key) not in drawn:
                drawn.add((method.authors_log, key))
                rx, rm, _ = refs[method.authors_log]
                if key == "updates":
                    from gcil_jax.timeto import authors_updates

                    rx = rx * (authors_updates(env, method.name, 1_000_000) / 1_000_000)
                keep = rx <= xmax[key] * 1.05
                ax.plot(rx[keep], rm[keep], color=c, lw=1.5, ls="--",
                        label=lab(f"{method.name}: authors' logs (3 seeds{', best so far' if best else ''})"))
            if best:  # the same statistic of ours, for a like-for-like reading
                ax.plot(x, np.maximum.accumulate(cov, 0).mean(1), color=c, lw=1, ls=":",
                        label=lab(f"{label}: ours, best so far"))
    for ax, (_, xlabel) in zip(axes, AXES):
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("coverage")
    fig.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 0.92), borderaxespad=0)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "curves.png"), dpi=100, bbox_inches="tight")
    plt.close(fig)


def run_cli(a) -> int:
    """``gcil-jax compare`` (its arguments ``a`` are parsed in ``gcil_jax.cli``); bad input raises
    ``ValueError`` before anything trains."""
    if bool(a.variants) == bool(a.from_run):
        raise ValueError("give either variants to train or --from-run LABEL=DIR, not both")
    if a.from_run:
        from gcil_jax.rundir import read_rows

        results, envs, run_recipes = {}, set(), {}
        for spec in a.from_run:
            label, sep, d = spec.partition("=")
            try:
                rows = read_rows(os.path.join(d, "metrics.jsonl"))
            except (OSError, ValueError):
                rows = []
            if not sep or not label or not rows:
                raise ValueError(f"--from-run {spec!r}: expected LABEL=DIR with DIR holding a run's metrics.jsonl")
            try:
                run_cfg = json.load(open(os.path.join(d, "config.json")))
                envs.add(run_cfg["env"])
            except (OSError, ValueError, KeyError, TypeError):
                raise ValueError(f"--from-run {spec!r}: {d}/config.json is missing or unreadable") from None
            if run_cfg.get("recipe"):
                run_recipes[label] = run_cfg["recipe"]
            if label in results:  # seeds trained as separate runs: pool them under one label
                try:
                    results[label] = pool_runs(results[label], rows)
                except ValueError as e:
                    raise ValueError(f"--from-run {spec!r}: {e}") from None
            else:
                results[label] = rows
        if len(envs) != 1:
            raise ValueError(f"--from-run directories are runs of different tasks: {', '.join(sorted(envs))}")
        env = envs.pop()
        os.makedirs(a.out, exist_ok=True)
        write(results, a.out, a.title or env, env=env, reference=not a.no_reference, recipes=run_recipes)
        print(f"wrote {a.out}/curves.csv and curves.png")
        return 0
    from gcil_jax import recipes

    # every variant valid before the first one trains
    base = recipes.resolve(a.env, a.recipe, (dict(seeds=a.seeds, total_steps=a.total_steps),), purpose="experiments")
    variants = variant_configs(a.variants, base)
    os.makedirs(a.out, exist_ok=True)
    results = run_variants(variants, a.out)
    write(results, a.out, a.title or f"{a.env}, {base.recipe} recipe", env=a.env, reference=not a.no_reference,
          recipes={label: base.recipe for label in results})
    print(f"wrote {a.out}/curves.csv and curves.png")
    return 0


