"""A run directory's files: its config, its metrics rows; errors that stop a run.

    config.json        resolved configuration
    metrics.csv/.jsonl one row per iteration
    coverage.png       coverage curve (per seed and mean)
    checkpoints/       orbax checkpoints of the full learner state
    tb/                TensorBoard events (with --tensorboard)
"""
from __future__ import annotations

import csv
import json
import os

from gcil_jax.config import Config, upgrade


class TrainingError(RuntimeError):
    """A run cannot go on (diverged, bad resume directory, ...); the message says why."""


ROW_KEYS = ("iteration", "env_steps", "coverage")


def read_rows(path: str) -> list[dict]:
    """A run's ``metrics.jsonl``: one JSON object per evaluated iteration (none if the file
    is absent); ``ValueError`` naming the line for anything else."""
    if not os.path.exists(path):
        return []
    rows = []
    with open(path) as f:
        for i, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}, line {i}: not JSON ({e})") from None
            if not isinstance(r, dict) or any(k not in r for k in ROW_KEYS):
                raise ValueError(f"{path}, line {i}: not a metrics row (needs {', '.join(ROW_KEYS)})")
            rows.append(r)
    return rows


def write_rows(out: str, rows: list[dict]) -> None:
    with open(os.path.join(out, "metrics.jsonl"), "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    if rows:
        keys = list(dict.fromkeys(k for r in rows for k in r))  # a resumed older run gains columns
        with open(os.path.join(out, "metrics.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys, restval="")
            w.writeheader()
            w.writerows(rows)


def load_run_config(run_dir: str, rebuild: bool = False) -> Config:
    """A run directory's saved Config (cheap: nothing is built or compiled); old config.json
    files are upgraded (``config.upgrade``).  With ``rebuild`` (resume, evaluation) a run that
    used a removed option is refused."""
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.exists(cfg_path):
        raise TrainingError(f"{run_dir!r} is not a run directory (no config.json)")
    try:
        with open(cfg_path) as f:
            d = json.load(f)
        if rebuild and isinstance(d, dict):
            upgrade(d, strict=True)
        return Config.from_dict(d)
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as e:
        raise TrainingError(f"{cfg_path!r} is not a gcil-jax config: {e}") from None
