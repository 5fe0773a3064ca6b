"""The paper's figures, one command each, for every task.

    gcil-jax experiment fig3 --env four_rooms --quick
    gcil-jax experiment fig4 --env block_pusher --quick

Figures (``NAME``):

- ``fig3``: goalGAIL vs HER vs GAIL (paper Figure 3).
- ``fig4``: expert relabeling on / off for BC, BC+HER and goalGAIL (Figure 4).
- ``fig5``: sub-optimal (eps-greedy + Gaussian-noise) experts: goalGAIL and BC+HER on noisy
  demos, HER as the floor (Figure 5).
- ``fig2``: Four Rooms coverage maps of BC with and without expert relabeling (Figure 2;
  reuses ``fig4``'s BC runs when they exist).
- ``fig6``: Four Rooms discriminator D(s, g) heat map of a goalGAIL run (Figure 6; reuses
  ``fig3``'s goalGAIL run when it exists).
- ``disc_inputs``: discriminator on (s,g), (s,s',g), (s,a,g) with 6 / 12 / 20 demos (appendix).

Each writes into ``--out`` (default ``results/figures/ENV/NAME[_quick]``): ``runs/LABEL/``
(full run directories: an interrupted figure resumes where it stopped), ``curves.csv``,
``curves.png`` (mean and one std over vmapped seeds against env steps, the authors' logged
curves dashed where they exist), and ``summary.json`` / ``summary.md`` (command, machine,
wall-clock, a table, and one line saying whether the paper's claim holds in this
measurement).  ``gcil-jax experiment report`` gathers every summary into
``docs/figures.md``.
"""
from __future__ import annotations

import csv
import dataclasses
import glob
import json
import os
import time

import numpy as np

from gcil_jax.experiments.compare import _seed_coverages, write
from gcil_jax.bench import machine as bench_machine
from gcil_jax import recipes
from gcil_jax.config import Config
from gcil_jax.demos import SUBOPTIMAL
from gcil_jax.experiments import ENVS, FIGURES
from gcil_jax.rundir import read_rows


# budgets: (seeds, env steps) per task, quick and full
BUDGET = {
    "four_rooms": {"quick": (3, 480_000), "full": (5, 1_800_000)},
    "block_pusher": {"quick": (2, 40_000), "full": (5, 650_000)},
    "fetch_pick_and_place": {"quick": (2, 40_000), "full": (5, 1_200_000)},
    "fetch_stack_two": {"quick": (2, 60_000), "full": (5, 1_200_000)},
}


def variants(name: str, env: str) -> list[tuple[str, dict]]:
    """(label, Config overrides) for a curve figure."""
    if name == "fig3":
        return [("goalgail", dict(algo="goalgail")), ("her", dict(algo="her")), ("gail", dict(algo="gail"))]
    if name == "fig4":
        out = []
        for algo in ("bc", "bc_her", "goalgail"):
            out += [(f"{algo}_relabel", dict(algo=algo)), (f"{algo}_norelabel", dict(algo=algo, expert_relabel=False))]
        return out
    if name == "fig5":
        eps, sigma = SUBOPTIMAL[env]
        noisy = dict(demo_eps=eps, demo_sigma=sigma)
        return [("goalgail_noisy", dict(algo="goalgail", **noisy)), ("bc_her_noisy", dict(algo="bc_her", **noisy)),
                ("her", dict(algo="her"))]
    if name == "disc_inputs":
        return [(f"{inp}_{n}demos", dict(algo="goalgail", disc_input=inp, n_demos=n))
                for n in (6, 12, 20) for inp in ("sg", "ssg", "sag")]
    if name == "fig2":
        return [("bc_relabel", dict(algo="bc")), ("bc_norelabel", dict(algo="bc", expert_relabel=False))]
    if name == "fig6":
        return [("goalgail", dict(algo="goalgail"))]
    raise ValueError(f"unknown figure {name!r}; choose from {', '.join(FIGURES)}")


def _same_config(run_dir: str, cfg: Config) -> bool:
    path = os.path.join(run_dir, "config.json")
    try:
        same = lambda c: dataclasses.replace(c, recipe="", recipe_version=0)  # noqa: E731  (the fields decide)
        return same(Config.from_dict(json.load(open(path)))) == same(cfg)
    except (OSError, ValueError, TypeError):
        return False


def identical_run(out: str, cfg: Config) -> str | None:
    """A run with exactly ``cfg`` in this figure's folder or a sibling figure's (the same
    ``_quick`` or full version), so that e.g. Figure 4's goalGAIL curve, Figure 5's HER and
    the appendix's (s,s',g) x 20 demos are Figure 3's runs rather than reruns.  Complete
    runs are preferred; ``None`` when there is none."""
    parent, me = os.path.dirname(out) or ".", os.path.basename(out)
    quick = me.endswith("_quick")
    figs = [me] + sorted(f for f in (os.listdir(parent) if os.path.isdir(parent) else [])
                         if f != me and f.endswith("_quick") == quick)
    found, n = [], None
    for fig in figs:
        runs = os.path.join(parent, fig, "runs")
        for label in sorted(os.listdir(runs)) if os.path.isdir(runs) else []:
            d = os.path.join(runs, label)
            if _same_config(d, cfg):
                n = _n_iters(cfg) if n is None else n
                rows = read_rows(os.path.join(d, "metrics.jsonl"))
                found.append((not (rows and rows[-1].get("iteration", 0) >= n), d))
    return min(found, key=lambda x: x[0])[1] if found else None


def _n_iters(cfg: Config) -> int:
    from gcil_jax import learner as budget
    from gcil_jax.config import make_env

    return budget.n_iters(cfg, make_env(cfg))


def run_variant(cfg: Config, run_dir: str, log=print) -> list[dict]:
    """Train ``cfg`` into ``run_dir``: skipped when complete, resumed when a checkpoint exists."""
    from gcil_jax.checkpoint import saved_steps
    from gcil_jax.driver import run

    n_iters = _n_iters(cfg)
    same = _same_config(run_dir, cfg)
    rows = read_rows(os.path.join(run_dir, "metrics.jsonl")) if same else []
    if rows and rows[-1]["iteration"] >= n_iters:
        log(f"  {os.path.relpath(run_dir)}: complete, reused")
        return rows
    resume = same and bool(saved_steps(os.path.join(run_dir, "checkpoints")))
    res = run(cfg, run_dir, resume=resume, progress=False, plot=True, log=lambda s: None, overwrite=True)
    if res.status != "done":
        raise KeyboardInterrupt(f"{run_dir} interrupted")
    return res.rows


def base_config(env: str, quick: bool, seeds: int | None, total_steps: int | None, recipe: str | None,
                eval_noise: float | None = None) -> Config:
    """The figure's settings on ``env``: the recipe (default: the task's ``experiments`` recipe) with
    the figure's budget; each variant resolves the recipe again for its method (:func:`variant_config`)."""
    s, t = BUDGET[env]["quick" if quick else "full"]
    noise = {} if eval_noise is None else {"eval_noise": eval_noise}  # default: the recipe's
    return recipes.resolve(env, recipe, (dict(seeds=seeds or s, total_steps=total_steps or t, **noise),),
                           purpose="experiments")


def variant_config(base: Config, kw: dict) -> Config:
    """Variant ``kw`` of a figure: ``base``'s recipe for the variant's method, the figure's budget, ``kw``."""
    budget = dict(seeds=base.seeds, total_steps=base.total_steps, eval_noise=base.eval_noise)
    if base.recipe not in recipes.names(base.env) or base != recipes.resolve(base.env, base.recipe, (budget,)):
        return dataclasses.replace(base, **kw).validate()  # a hand-built base: plain overrides
    return recipes.resolve(base.env, base.recipe, (budget, kw))


def _bc_to_env_axis(rows: list[dict], cfg: Config, horizon: int) -> list[dict]:
    """BC takes no env steps: put its curve on the env-step axis of the env methods with the
    same update count (the schedule's updates per env step)."""
    per_update = cfg.n_envs * horizon / cfg.updates_per_cycle
    return [dict(r, env_steps=int(r["updates"] * per_update)) for r in rows]


def final(rows: list[dict], k: int = 2) -> float:
    """Mean coverage over the last ``k`` evaluations (all seeds)."""
    return float(np.mean([r["coverage"] for r in rows[-k:]]))


def area(rows: list[dict]) -> float:
    """Mean coverage over all evaluations: higher = learns sooner."""
    return float(np.mean([r["coverage"] for r in rows]))


MARGIN = 0.02  # "beats" = higher coverage by more than this


def claim(name: str, res: dict[str, list[dict]]) -> str:
    """One line: does the paper's claim hold in this measurement (with the numbers)?"""
    f = {k: final(v) for k, v in res.items()}
    a = {k: area(v) for k, v in res.items()}
    yes = lambda b: "holds" if b else "does not hold"  # noqa: E731
    beats = lambda x, y: x > y + MARGIN  # noqa: E731
    if name == "fig3":
        ok = beats(f["goalgail"], f["her"]) and beats(f["goalgail"], f["gail"])
        return (f"goalGAIL beats HER and GAIL at the end of the budget (by > {MARGIN}): {yes(ok)} "
                f"(final coverage goalGAIL {f['goalgail']:.2f}, HER {f['her']:.2f}, GAIL {f['gail']:.2f}).")
    if name == "fig4":
        parts = []
        for algo, key in (("bc", "final"), ("bc_her", "mean"), ("goalgail", "mean")):
            v = f if key == "final" else a
            on, off = v[f"{algo}_relabel"], v[f"{algo}_norelabel"]
            parts.append(f"{algo}: {yes(beats(on, off))} ({key} {on:.2f} vs {off:.2f})")
        return (f"expert relabeling helps (by > {MARGIN}; BC at the end, BC+HER and goalGAIL over the run): "
                + "; ".join(parts) + ".")
    if name == "fig5":
        ok = beats(f["goalgail_noisy"], f["bc_her_noisy"])
        return (f"with a sub-optimal expert goalGAIL beats BC+HER (by > {MARGIN}): {yes(ok)} (final goalGAIL {f['goalgail_noisy']:.2f}, "
                f"BC+HER {f['bc_her_noisy']:.2f}, HER without demos {f['her']:.2f}).")
    if name == "disc_inputs":
        parts, ok = [], True
        for n in (6, 12, 20):
            so, sa = max(f[f"sg_{n}demos"], f[f"ssg_{n}demos"]), f[f"sag_{n}demos"]
            ok &= so >= sa - 2 * MARGIN
            parts.append(f"{n} demos: sg {f[f'sg_{n}demos']:.2f}, ssg {f[f'ssg_{n}demos']:.2f}, sag {sa:.2f}")
        flat = max(f.values()) - min(f.values()) <= MARGIN
        return (f"a state-only discriminator does as well as (s,a,g) (within {2 * MARGIN}): {yes(ok)} ({'; '.join(parts)})"
                + ("; all variants within 0.02 of each other: nothing told apart at this budget." if flat else "."))
    if name == "fig2":
        on, off = f["bc_relabel"], f["bc_norelabel"]
        return (f"BC with expert relabeling reaches more of the map (by > {MARGIN}): {yes(beats(on, off))} "
                f"(final coverage {on:.2f} vs {off:.2f}).")
    raise ValueError(name)


def _table(res: dict[str, list[dict]], n_cols: int = 6) -> str:
    n = max(len(v) for v in res.values())
    idx = sorted(set(int(round(i)) for i in np.linspace(0, n - 1, min(n, n_cols))))
    xs = max(res.values(), key=len)
    head = "| variant | " + " | ".join(f"{xs[i]['env_steps'] / 1000:g}k" for i in idx) + " | wall s |"
    lines = [head, "|" + "---|" * (len(idx) + 2)]
    for label, rows in res.items():
        cells = []
        for i in idx:
            if i < len(rows):
                cov = [v for k, v in rows[i].items() if k.startswith("coverage_seed")]
                cells.append(f"{np.mean(cov):.2f} ± {np.std(cov):.2f}")
            else:
                cells.append("")
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {rows[-1]['wall_time']:.0f} |")
    return "\n".join(lines)


def run_figure(name: str, env: str, out: str, base: Config, command: str, log=print) -> dict:
    from gcil_jax import learner as budget
    from gcil_jax.config import make_env

    if name in ("fig2", "fig6") and env != "four_rooms":
        raise ValueError(f"{name} draws Four Rooms maps; it has no {env} version")
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    res: dict[str, list[dict]] = {}
    base_env = make_env(base)
    horizon = base_env.horizon
    run_dirs = {}
    for label, kw in variants(name, env):
        cfg = variant_config(base, kw)
        if not cfg.uses_env:  # no env steps: as many updates as the env methods make in the budget
            cfg = dataclasses.replace(cfg, total_steps=budget.total_updates(base, base_env))
        run_dir = identical_run(out, cfg) or os.path.join(out, "runs", label)
        if os.path.exists(os.path.join(run_dir, "config.json")) and not _same_config(run_dir, cfg):
            raise ValueError(f"{run_dir} holds a run with another configuration (other --seeds, --total-steps or "
                             "--recipe?); give a new --out folder rather than overwrite it")
        unit = "env steps" if cfg.uses_env else "updates"
        log(f"{name} / {label}: {cfg.algo}, {cfg.seeds} seeds, {cfg.total_steps:,} {unit} -> {run_dir}")
        t = time.perf_counter()
        rows = run_variant(cfg, run_dir, log)
        if not cfg.uses_env:
            rows = _bc_to_env_axis(rows, cfg, horizon)
        res[label], run_dirs[label] = rows, run_dir
        log(f"  {time.perf_counter() - t:.0f} s, final coverage {rows[-1]['coverage']:.3f}")
    pics = []
    if name == "fig6":
        from gcil_jax.plots import plot_disc_map

        pics.append(plot_disc_map(run_dirs["goalgail"], os.path.join(out, "disc_map.png")))
        line = disc_claim(run_dirs["goalgail"])
    elif name == "fig2":
        from gcil_jax.plots import plot_coverage_map

        for label in res:
            title = "BC, expert relabeling " + ("off" if "norelabel" in label else "on")
            pics.append(plot_coverage_map(run_dirs[label], os.path.join(out, f"coverage_map_{label}.png"), title=title))
        line = claim_line(name, env, base.recipe, res)
    else:
        write(res, out, f"{name}: {env}, {base.seeds} seeds, `{base.recipe}` recipe", env=env, reference=(name == "fig3"),
              recipes={label: base.recipe for label in res})
        pics.append(os.path.join(out, "curves.png"))
        line = claim_line(name, env, base.recipe, res)
    wall = sum(rows[-1]["wall_time"] for rows in res.values())  # the runs' own time: stable when reused
    summary = {"figure": name, "env": env, "command": command, "machine": bench_machine(), "wall_s": round(wall, 1),
               "claim": line, "pngs": [os.path.relpath(p, out) for p in pics],
               "final": {k: round(final(v), 4) for k, v in res.items()}, "table": _table(res)}
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write(summary_md(summary, out))
    log(f"{name} ({env}): {line}  [{wall:.0f} s of training, {time.perf_counter() - t0:.0f} s now; {out}]")
    return summary


def axis_note(env: str, recipe: str, total_steps: int, per_step: float) -> str:
    """Which axis a figure's claim judges, and whether it reads sample efficiency (the paper's
    claim): only a recipe that makes the authors' policy updates per env step does."""
    from gcil_jax.timeto import authors_updates

    theirs = authors_updates(env, "goalgail", 1_000_000) / 1_000_000
    same = abs(per_step - theirs) <= 0.05 * theirs
    return (f"Judged at {total_steps:,} env steps, `{recipe}` recipe: {per_step:.2g} updates per env step "
            f"(the authors': {theirs:.2g}; {'a' if same else 'not a'} reading of sample efficiency).")


def folder_version(out: str, figure: str) -> tuple[str, bool]:
    """A figure folder's recipe tag ("" for the task's experiments recipe) and whether it is the
    quick version, from its name NAME[_RECIPE][_quick]."""
    tag = os.path.basename(out.rstrip("/"))[len(figure):]
    quick = tag.endswith("_quick")
    return tag.removesuffix("_quick").strip("_"), quick


def claim_line(name: str, env: str, recipe: str, res: dict[str, list[dict]]) -> str:
    """The figure's claim with the axis it judges: the budget and updates per env step of its
    longest run (BC's rows are already on that run's axis)."""
    line = claim(name, res)
    if name == "fig6":
        return line
    last = max((rows[-1] for rows in res.values()), key=lambda r: r["env_steps"])
    return f"{line} {axis_note(env, recipe, last['env_steps'], last['updates'] / last['env_steps'])}"


def rows_from_csv(path: str) -> dict[str, list[dict]]:
    """A figure's ``curves.csv`` back as each variant's metric rows (per-seed coverages, the
    second metrics where logged)."""
    res: dict[str, list[dict]] = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            cov = [float(x) for x in r["coverage_per_seed"].split()]
            row = {"iteration": int(r["iteration"]), "env_steps": int(float(r["env_steps"])),
                   "updates": int(float(r["updates"])), "wall_time": float(r["wall_time"]),
                   "coverage": float(np.mean(cov)), **{f"coverage_seed{i}": c for i, c in enumerate(cov)}}
            row.update({k[:-len("_mean")]: float(v) for k, v in r.items() if k.endswith("_mean") and k != "coverage_mean" and v})
            res.setdefault(r["label"], []).append(row)
    return res


def redraw(root: str = "results/figures", log=print) -> list[str]:
    """Every figure under ``root`` redrawn from its own ``curves.csv`` (no training): the curve
    panels, the table and the claim line with the axis it judges."""
    done = []
    for path in sorted(glob.glob(os.path.join(root, "*", "*", "summary.json"))):
        out = os.path.dirname(path)
        with open(path) as f:
            s = json.load(f)
        csv_path = os.path.join(out, "curves.csv")
        if s.get("figure") in ("fig2", "fig6") or not os.path.exists(csv_path):
            continue
        res = rows_from_csv(csv_path)
        recipe = folder_version(out, s["figure"])[0] or recipes.default_name(s["env"], "experiments")
        seeds = len(_seed_coverages(next(iter(res.values()))[-1]))
        write(res, out, f"{s['figure']}: {s['env']}, {seeds} seeds, `{recipe}` recipe", env=s["env"],
              reference=(s["figure"] == "fig3"), recipes={label: recipe for label in res})
        s["claim"] = claim_line(s["figure"], s["env"], recipe, res)
        s["table"] = _table(res)
        with open(path, "w") as f:
            json.dump(s, f, indent=2)
        with open(os.path.join(out, "summary.md"), "w") as f:
            f.write(summary_md(s, out))
        done.append(out)
        log(f"redrew {out}")
    return done


def disc_claim(run_dir: str, goal=(-17.0, -17.0)) -> str:
    """Figure 6's reading: D(s, g) is highest near the goal (and along the way there).
    Measured as the mean sigmoid(D) within 3 of the goal against the free map's mean."""
    from gcil_jax.plots import disc_grid

    _, g, xs, v = disc_grid(run_dir, goal)
    X, Y = np.meshgrid(xs, xs)
    free = ~np.isnan(v)
    near = free & (np.hypot(X - g[0], Y - g[1]) < 3.0)
    dn, dm = float(v[near].mean()), float(v[free].mean())
    return (f"D(s, g) is higher near the goal than over the map: {'holds' if dn > dm else 'does not hold'} "
            f"(mean sigmoid D {dn:.2f} within 3 of goal ({g[0]:g}, {g[1]:g}) vs {dm:.2f} over the free map).")


def final_per_seed(curves_csv: str, k: int = 2) -> dict[str, np.ndarray]:
    """Each variant's final score per seed from a figure's curves.csv: the seed's coverage
    averaged over the variant's last ``k`` evaluations."""
    return {label: np.mean([_seed_coverages(r) for r in rows[-k:]], axis=0)
            for label, rows in rows_from_csv(curves_csv).items()}


def aggregates_md(out: str) -> str:
    """The figure's final scores as mean ± std beside the IQM with a 95% bootstrap interval
    (empty where the figure has no curves.csv)."""
    from gcil_jax import stats

    path = os.path.join(out, "curves.csv")
    if not os.path.exists(path):
        return ""
    return stats.table(final_per_seed(path))


def summary_md(s: dict, out: str) -> str:
    lines = [f"### {s['figure']} — {s['env']}", "", f"`{s['command']}`", "",
             f"Machine: {s['machine']}; wall-clock {s['wall_s']:.0f} s: the sum of the runs' training and evaluation "
             "time, compile excluded (other runs shared the 2 cores).", ""]
    lines += [f"![{s['figure']} {s['env']}]({p})" for p in s["pngs"]]
    lines += ["", s["table"], ""]
    agg = aggregates_md(out)
    if agg:
        lines += ["Final coverage (each seed's last two evaluations) over seeds: mean ± std, and the interquartile "
                  "mean with a 95% stratified-bootstrap interval (rliable):", "", agg, ""]
    lines += [f"**Claim:** {s['claim']}", ""]
    return "\n".join(lines)


def report(root: str = "results/figures", out: str = "docs/figures.md") -> str:
    """Gather every ``summary.json`` under ``root`` into one Markdown page."""
    paths = sorted(glob.glob(os.path.join(root, "*", "*", "summary.json")))
    if not paths:  # never replace the report with an empty one (a mistyped --root)
        raise ValueError(f"no figure summaries under {root!r} (expected {root}/ENV/NAME/summary.json)")
    order = {n: i for i, n in enumerate(FIGURES)}

    def load(p: str) -> dict:
        try:
            with open(p) as f:
                s = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"{p}: not JSON ({e})") from None
        missing = [k for k in ("env", "figure", "claim", "pngs", "table", "command", "machine", "wall_s") if not isinstance(s, dict) or k not in s]
        if missing:
            raise ValueError(f"{p}: not a figure summary (lacks {', '.join(missing)})")
        return s | {"_dir": os.path.dirname(p)}

    sums = sorted((load(p) for p in paths),
                  key=lambda s: (ENVS.index(s["env"]) if s["env"] in ENVS else 99, order.get(s["figure"], 99), s["_dir"]))
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    rel = lambda p, d: os.path.relpath(os.path.join(d, p), os.path.dirname(out) or ".")  # noqa: E731
    lines = ["# Results: the paper's figures, measured", "",
             "Generated by `gcil-jax experiment report` from `results/figures/*/*/summary.json`;",
             "each section gives the command that produced it, as it was run (figures made before 2026-12-17",
             "ran as `python -m experiments.figures ...` with `--schedule` for today's `--recipe`). Curves: mean and one standard deviation",
             "over vmapped seeds; dashed lines are the authors' logged runs where they exist. A claim",
             f"\"holds\" only when the difference exceeds {MARGIN} coverage; \"final\" is the mean of the last two",
             "evaluations over all seeds, \"mean\" the mean over the whole run. The figures use the `fast`",
             "recipe (2x64 networks, constant learning rates), not the training default `tuned`, unless the",
             "version names another (`paper`: the authors' schedule, sizes and initialisers). Throughput (`gcil-jax bench`) and the",
             "Stable-Baselines3 comparison are in [benchmarks/README.md](../benchmarks/README.md).", "",
             "Budgets: `--quick` is 3 seeds x 480k env steps on Four Rooms and 2 seeds x 40k (Fetch Stack",
             "Two 60k) on the MuJoCo tasks, far below the paper's 650k-1.2M there: the quick MuJoCo claims",
             "say what this short run shows (mostly: nothing learned yet but BC), not what the paper's",
             "budget would. The full versions (5 seeds; 1.8M / 650k / 1.2M env steps) are marked `full`.", ""]
    lines += ["| env | figure | version | claim |", "|---|---|---|---|"]
    def ver(s: dict) -> str:
        sched, quick = folder_version(s["_dir"], s["figure"])
        return ("quick" if quick else "full") + (f", `{sched}` recipe" if sched else "")
    lines += [f"| {s['env']} | {s['figure']} | {ver(s)} | {s['claim']} |" for s in sums]
    lines.append("")
    for s in sums:
        body = summary_md(dict(s, pngs=[rel(p, s["_dir"]) for p in s["pngs"]]), s["_dir"])  # reads its curves.csv
        lines.append(body)
    text = "\n".join(lines)
    with open(out, "w") as f:
        f.write(text)
    return out


def run_cli(a, command: str) -> int:
    """``gcil-jax experiment`` (its arguments ``a`` are parsed in ``gcil_jax.cli``): one figure,
    every figure, or the report.  Bad input raises ``ValueError``."""
    if a.name == "report":
        print(f"wrote {report(a.root)}")
        return 0
    if a.name == "redraw":
        if not redraw(a.root):
            raise ValueError(f"no figure with a curves.csv under {a.root!r} (expected {a.root}/ENV/NAME/)")
        print(f"wrote {report(a.root)}")
        return 0
    envs = ENVS if a.env == "all" else tuple(x for x in a.env.split(",") if x)
    bad = [e for e in envs if e not in ENVS]
    if bad or not envs:
        raise ValueError(f"unknown env {(bad or [a.env])[0]!r}; choose from {', '.join(ENVS)} or all")
    names = FIGURES if a.name == "all" else (a.name,)
    if a.out and (len(names) > 1 or len(envs) > 1):
        raise ValueError("--out takes one figure and one env")
    for env in envs:
        for name in names:
            if name in ("fig2", "fig6") and env != "four_rooms":
                if a.name == "all" or len(envs) > 1:
                    continue
                raise ValueError(f"{name} draws Four Rooms maps; it has no {env} version")
            base = base_config(env, a.quick, a.seeds, a.total_steps, a.recipe, a.eval_noise)
            tag = "" if base.recipe == recipes.default_name(env, "experiments") else f"_{base.recipe}"
            out = a.out or os.path.join(a.root, env, name + tag + ("_quick" if a.quick else ""))
            run_figure(name, env, out, base, command)
    return 0
