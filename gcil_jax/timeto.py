"""Time to a result: wall-clock seconds from the command to the first evaluation at or above
a coverage target, per seed, compile included (``gcil-jax bench --time-to COVERAGE``).

One training run of the task's recipe (default: its default recipe) with N vmapped seeds,
stopped when every seed has reached the target or the time budget is spent.  Beside it:
the authors' budget to the same level, where their logs (Four Rooms, Pick & Place) or the
paper's figure (Block Pusher) say when they reached it, turned into seconds at this run's
measured update rate per seed (their updates to the target / our updates per second per
seed): what their schedule would cost on this machine with this recipe's networks.
"""
from __future__ import annotations

import shutil
import tempfile
import time

import numpy as np

from gcil_jax.config import Config

# The paper's Figure 3 read by eye where no logs are public: (env steps, coverage) of goalGAIL.
PAPER_POINTS = {"block_pusher": {"goalgail": [(650_000, 0.77)], "gail": [(650_000, 0.5)], "her": [(650_000, 0.04)]}}
AUTHORS_MODE = {"goalgail": "gail_her", "gail": "gail", "her": "her"}


def authors_steps_to(env: str, algo: str, target: float) -> tuple[int | None, str]:
    """Env steps at which the authors' mean curve first reaches ``target`` (None: never, or no
    record) and where that comes from."""
    from gcil_jax.experiments.compare import reference_curves

    curves = reference_curves(env)
    if algo in AUTHORS_MODE and AUTHORS_MODE[algo] in curves:
        steps, mean, _ = curves[AUTHORS_MODE[algo]]
        hit = np.nonzero(mean >= target)[0]
        return (int(steps[hit[0]]) if hit.size else None), "the authors' logs, mean of 3 seeds"
    pts = PAPER_POINTS.get(env, {}).get(algo, [])
    hit = [s for s, c in pts if c >= target]
    return (hit[0] if hit else None), ("the paper's Figure 3, read from the plot" if pts else "no record")


def authors_updates(env_name: str, algo: str, steps: int) -> int:
    """The authors' policy updates over ``steps`` env steps: their schedule, the ``paper`` recipe."""
    from gcil_jax.config import make_env
    from gcil_jax.recipes import resolve

    cfg = resolve(env_name, "paper", ({"algo": algo},))
    return int(round(steps * cfg.updates_per_cycle / (cfg.n_envs * make_env(cfg).horizon)))


TOL = 1e-6  # coverage is a float32 share of the evaluation goals: 89 of 100 reads 0.88999999


def first_hits(rows: list[dict], seeds: list[int], target: float) -> dict[int, dict]:
    """Per seed, the first evaluation row at or above ``target``: its time since the command,
    env steps, updates and coverage (seeds that never got there are left out)."""
    hit: dict[int, dict] = {}
    for row in rows:
        for s in seeds:
            if s not in hit and row[f"coverage_seed{s}"] >= target - TOL:
                hit[s] = {"seconds": row["since_command_s"], "env_steps": row["env_steps"], "updates": row["updates"],
                          "coverage": round(row[f"coverage_seed{s}"], 4)}
    return hit


def run(cfg: Config, target: float, budget_s: float, t_cmd: float, out: str | None = None, log=print) -> dict:
    """Train ``cfg`` until each seed's coverage reaches ``target`` (or ``budget_s`` seconds since
    ``t_cmd``, a ``time.time()`` taken when the command started); returns the per-seed times."""
    from gcil_jax.driver import run as train

    seeds = [cfg.seed + i for i in range(cfg.seeds)]
    rows_seen = []

    def stop_when(row: dict) -> bool:
        now = time.time() - t_cmd
        rows_seen.append(dict(row, since_command_s=round(now, 1)))
        return len(first_hits(rows_seen, seeds, target)) == len(seeds) or now >= budget_s

    folder = out or tempfile.mkdtemp(prefix="gcil-jax-time-to-")
    log(f"training {cfg.env} {cfg.algo} (recipe {cfg.recipe}), {cfg.seeds} seed{'s' if cfg.seeds > 1 else ''} "
        f"to coverage {target} (at most {budget_s:.0f} s) in {folder}")
    try:
        res = train(cfg, folder, progress=False, plot=False, stop_when=stop_when, overwrite=out is not None, log=log)
    finally:
        if out is None:
            shutil.rmtree(folder, ignore_errors=True)
    last = rows_seen[-1] if rows_seen else {}
    upd_per_s_seed = float(np.mean([r["updates_per_s"] for r in rows_seen])) / cfg.seeds if rows_seen else float("nan")
    steps, source = authors_steps_to(cfg.env, cfg.algo, target)
    authors = {"source": source, "env_steps": steps}
    if steps is not None:
        upd = authors_updates(cfg.env, cfg.algo, steps)
        authors.update(updates=upd, seconds_at_our_rate=round(upd / upd_per_s_seed, 1))
    hit = first_hits(rows_seen, seeds, target)
    per_seed = {str(s): hit.get(s) for s in seeds}
    reached = [v["seconds"] for v in per_seed.values() if v is not None]
    return {"env": cfg.env, "algo": cfg.algo, "recipe": cfg.recipe, "seeds": cfg.seeds, "target": target,
            "budget_s": budget_s, "status": res.status, "per_seed": per_seed,
            "reached": f"{len(reached)}/{cfg.seeds}",
            "median_s": float(np.median(reached)) if len(reached) == cfg.seeds else None,
            "max_s": max(reached) if len(reached) == cfg.seeds else None,
            "last_coverage": last.get("coverage"), "last_since_command_s": last.get("since_command_s"),
            "updates_per_s_per_seed": round(upd_per_s_seed, 1), "authors": authors,
            "rows": [{k: r[k] for k in ("iteration", "env_steps", "updates", "coverage", "since_command_s")}
                     | {f"coverage_seed{s}": r[f"coverage_seed{s}"] for s in seeds} for r in rows_seen]}


def _seeds_text(res: dict) -> str:
    ids = list(res["per_seed"])
    return f"seed {ids[0]}" if len(ids) == 1 else f"{len(ids)} vmapped seeds ({ids[0]}-{ids[-1]})"


def markdown(res: dict) -> str:
    lines = [f"time to coverage {res['target']}: {res['env']} {res['algo']} (recipe {res['recipe']}), "
             f"{_seeds_text(res)}, {res['reached']} reached within {res['budget_s']:.0f} s",
             "", "| seed | seconds from the command | env steps | updates | coverage |", "|---|---|---|---|---|"]
    for s, v in res["per_seed"].items():
        lines.append(f"| {s} | {v['seconds']} | {v['env_steps']:,} | {v['updates']:,} | {v['coverage']} |" if v
                     else f"| {s} | not reached | | | |")
    a = res["authors"]
    lines.append("")
    if a["env_steps"] is None:
        lines.append(f"authors: no point at or above {res['target']} ({a['source']})")
    else:
        lines.append(f"authors: {a['env_steps']:,} env steps = {a['updates']:,} updates ({a['source']}), "
                     f"{a['seconds_at_our_rate']:,} s at this run's {res['updates_per_s_per_seed']:,} updates/s per seed")
    return "\n".join(lines)


def config_for(env: str, recipe: str | None, algo: str | None, seeds: int, devices: int, seed: int = 0) -> Config:
    from gcil_jax.recipes import resolve

    layer = {"seeds": seeds, "devices": devices, "seed": seed}
    if algo:
        layer["algo"] = algo
    return resolve(env, recipe, (layer,))


def main(env: str, target: float, seeds: int, recipe: str | None, algo: str | None, budget_s: float,
         devices: int, out: str | None, t_cmd: float, command: str = "", seed: int = 0) -> dict:
    from gcil_jax.bench import machine, write

    cfg = config_for(env, recipe, algo, seeds, devices, seed)
    res = run(cfg, target, budget_s, t_cmd)
    res.update(machine=machine(), command=command)
    text = (f"`{command}`\n\n" if command else "") + f"machine: {res['machine']}\n\n" + markdown(res)
    print("\n" + text, flush=True)
    if out:
        write(out, res, text)
    return res
