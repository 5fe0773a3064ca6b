"""Aggregate statistics over seeds: mean ± std beside the interquartile mean (IQM) with a
stratified-bootstrap 95% confidence interval (rliable, Agarwal et al. 2021), the summary the
RL community reads for a handful of seeds."""
from __future__ import annotations

import warnings

import numpy as np


def final_scores(rows: list[dict], k: int = 2) -> np.ndarray:
    """Each seed's final score of one run's metrics rows: its coverage averaged over the last
    ``k`` evaluations (as the figures' "final")."""
    if not rows:
        return np.zeros(0)
    names = sorted((n for n in rows[-1] if n.startswith("coverage_seed")), key=lambda n: int(n[len("coverage_seed"):]))
    if not names:
        return np.array([np.mean([r["coverage"] for r in rows[-k:]])])
    return np.array([np.mean([r[n] for r in rows[-k:] if n in r]) for n in names])


def aggregate(scores, reps: int = 2000, seed: int = 0) -> dict:
    """``{n, mean, std, iqm, iqm_lo, iqm_hi}`` of one score per seed; the interval is rliable's
    percentile bootstrap over seeds (``reps`` resamples, seeded: the same scores give the same
    interval)."""
    from rliable import library as rly
    from rliable import metrics

    x = np.asarray(scores, np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError("no scores to aggregate")
    # rliable draws its resamples from NumPy's global generator: seed it here, and put it back
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch's notice about its RandomState argument, which rliable passes
            warnings.simplefilter("ignore", FutureWarning)
            point, ci = rly.get_interval_estimates({"x": x[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]),
                                                   reps=reps, random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(saved)
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std()), "iqm": float(point["x"][0]),
            "iqm_lo": float(ci["x"][0, 0]), "iqm_hi": float(ci["x"][1, 0])}


def cell(a: dict) -> str:
    """``mean ± std | IQM [lo, hi]`` as two Markdown table cells."""
    return f"{a['mean']:.3f} ± {a['std']:.3f} | {a['iqm']:.3f} [{a['iqm_lo']:.3f}, {a['iqm_hi']:.3f}]"


def table(named: dict[str, "np.ndarray"], what: str = "variant") -> str:
    """A Markdown table of :func:`aggregate` per name."""
    lines = [f"| {what} | seeds | mean ± std | IQM [95% CI] |", "|---|---|---|---|"]
    for name, scores in named.items():
        a = aggregate(scores)
        lines.append(f"| {name} | {a['n']} | {cell(a)} |")
    return "\n".join(lines)
