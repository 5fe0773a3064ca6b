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


def _four_rooms_axes(ax):
    from gcil_jax.envs import four_rooms as fr

    wall = fr.WALLS.T.astype(float)  # rows = y
    ax.imshow(np.where(wall > 0, 0.15, np.nan), cmap="gray", vmin=0, vmax=1, origin="lower",
              extent=(-20.5, 4.5, -20.5, 4.5), interpolation="nearest")
    ax.plot(*fr.START, marker="*", color="gold", ms=14, mec="k")
    ax.set_xlim(-20.5, 4.5)
    ax.set_ylim(-20.5, 4.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _check_map_run(run_dir: str, seed_index: int, need_disc: bool = False):
    """Refuse a map plot of a run it cannot draw before anything is restored or compiled."""
    from gcil_jax.rundir import load_run_config

    cfg = load_run_config(run_dir)
    if cfg.env != "four_rooms":
        raise ValueError(f"map plots are drawn for four_rooms only, this run is {cfg.env!r}")
    if need_disc and not cfg.uses_disc:
        raise ValueError(f"run {run_dir!r} ({cfg.algo}) has no discriminator; use a gail or goalgail run")
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"--seed-index must be in [0, {cfg.seeds - 1}]" if cfg.seeds > 1
                         else "--seed-index must be 0: the run has one seed")


def plot_coverage_map(run_dir: str, out: str, seed_index: int = 0, title: str | None = None,
                      checkpoint: str | int = "best", **_) -> str:
    """Each evaluation cell coloured by whether the policy of one checkpoint (default: the best)
    reaches it (paper Figure 2)."""
    from gcil_jax.runs import restore_run

    _check_map_run(run_dir, seed_index)
    cfg, env, fns, learner, meta = restore_run(run_dir, checkpoint=checkpoint)
    reached = np.asarray(fns.evaluate_goals(learner))[seed_index]
    goals = np.asarray(env.eval_goals())
    fig, ax = plt.subplots(figsize=(5, 5))
    _four_rooms_axes(ax)
    ax.scatter(goals[reached, 0], goals[reached, 1], s=22, marker="s", color="tab:green", label="reached")
    ax.scatter(goals[~reached, 0], goals[~reached, 1], s=22, marker="s", color="tab:red", label="not reached")
    steps = int(np.asarray(learner.env_steps)[seed_index])
    when = f"{steps:,} env steps" if steps else f"{int(np.asarray(learner.updates)[seed_index]):,} updates"
    which = {"best": " (best)", "latest": " (newest)"}.get(str(checkpoint), "")
    ax.set_title(f"{title or cfg.algo}, seed {cfg.seed + seed_index}, {when}{which}: coverage {reached.mean():.2f}",
                 fontsize=9)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def disc_grid(run_dir: str, goal=None, seed_index: int = 0, n: int = 93, checkpoint: str | int = "best"):
    """``sigmoid(D(s, ., g))`` on an ``n x n`` grid over the Four Rooms map for one goal; for
    (s,s',g) and (s,a,g) inputs D is averaged over eight 0.2-long moves from s.  Returns
    (config, goal, grid xs, values with NaN inside walls)."""
    import jax
    import jax.numpy as jnp

    from gcil_jax.envs import four_rooms as fr
    from gcil_jax.runs import restore_run

    _check_map_run(run_dir, seed_index, need_disc=True)
    cfg, env, fns, learner, meta = restore_run(run_dir, checkpoint=checkpoint)
    one = jax.tree.map(lambda x: x[seed_index], learner)
    g = np.asarray(goal if goal is not None else (-17.0, -17.0), np.float32)
    xs = np.linspace(-19.5, 3.5, n, dtype=np.float32)
    X, Y = np.meshgrid(xs, xs)
    s = np.stack([X.ravel(), Y.ravel()], -1)
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    acts = np.stack([np.cos(ang), np.sin(ang)], -1).astype(np.float32)
    vals = []
    for a in acts:
        aa = np.broadcast_to(a, s.shape)
        logit = fns.disc_logit(one, jnp.asarray(s), jnp.asarray(aa), jnp.asarray(s + 0.2 * aa),
                               jnp.broadcast_to(jnp.asarray(g), s.shape))
        vals.append(np.asarray(jax.nn.sigmoid(logit)))
    v = np.mean(vals, 0).reshape(X.shape)
    v = np.where(np.asarray(fr.in_wall(jnp.asarray(s))).reshape(X.shape), np.nan, v)
    return cfg, g, xs, v


def plot_disc_map(run_dir: str, out: str, goal=None, seed_index: int = 0, checkpoint: str | int = "best", **_) -> str:
    """``sigmoid(D(s, ., g))`` over the Four Rooms map for one goal (paper Figure 6)."""
    cfg, g, xs, v = disc_grid(run_dir, goal, seed_index, checkpoint=checkpoint)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    im = ax.imshow(v, origin="lower", extent=(xs[0], xs[-1], xs[0], xs[-1]), cmap="viridis")
    _four_rooms_axes(ax)
    ax.plot(*g, marker="X", color="red", ms=12, mec="w")
    fig.colorbar(im, ax=ax, label="sigmoid D(s, ., g)")
    ax.set_title(f"discriminator ({cfg.disc_input}) for goal ({g[0]:g}, {g[1]:g})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_curve_from_run(run_dir: str, out: str, **_) -> str:
    import os

    from gcil_jax.rundir import read_rows

    path = os.path.join(run_dir, "metrics.jsonl")
    if not os.path.exists(path):
        raise ValueError(f"{run_dir!r} has no metrics.jsonl")
    rows = read_rows(path)
    if not rows:
        raise ValueError(f"{run_dir!r} has no finished iteration yet (metrics.jsonl is empty)")
    coverage_curve(rows, out)
    return out
