"""Plots: coverage curves (per seed and mean)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def coverage_curve(rows: list[dict], path: str, title: str = "") -> None:
    """Coverage against env steps (updates when no env steps were taken)."""
    if not rows:
        return
    xkey = "env_steps" if rows[-1]["env_steps"] > 0 else "updates"
    x = np.array([r[xkey] for r in rows])
    seeds = sorted(k for k in rows[0] if k.startswith("coverage_seed"))
    fig, ax = plt.subplots(figsize=(6, 4))
    for k in seeds:
        ax.plot(x, [r[k] for r in rows], color="tab:blue", alpha=0.3, lw=1)
    ax.plot(x, [r["coverage"] for r in rows], color="tab:blue", lw=2, label=f"mean of {len(seeds)} seed(s)")
    ax.set_xlabel(xkey.replace("_", " "))
    ax.set_ylabel("coverage")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
