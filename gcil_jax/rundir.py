"""A run directory's files: its config, its metrics rows; errors that stop a run.

    config.json        resolved configuration
    metrics.jsonl      one row per iteration, appended and flushed as each iteration ends
    metrics.csv        the same rows as a table (rewritten whole, atomically)
    coverage.png       coverage curve (per seed and mean)
    checkpoints/       orbax checkpoints of the full learner state (each with its metrics rows)
    tb/                TensorBoard events (with --tensorboard)
    run.lock           held while a process writes the run (its PID and host)
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import socket
import time

from gcil_jax.config import Config, upgrade


class TrainingError(RuntimeError):
    """A run cannot go on (diverged, bad resume directory, ...); the message says why."""


ROW_KEYS = ("iteration", "env_steps", "coverage")


# Everything a run writes into its folder (``--overwrite`` removes exactly these).
RUN_FILES = ("config.json", "metrics.jsonl", "metrics.csv", "coverage.png", "coverage_map.png", "disc_map.png",
             "checkpoints", "tb", "damaged_checkpoints")


def read_rows(path: str, tolerant: bool = False) -> list[dict]:
    """A run's ``metrics.jsonl``: one JSON object per evaluated iteration (none if the file
    is absent).  A last line cut short by an interrupted append is skipped; with ``tolerant``
    the rows are read up to the first damaged line, else ``ValueError`` names that line."""
    if not os.path.exists(path):
        return []
    rows = []
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().split("\n")
    except (OSError, UnicodeDecodeError) as e:
        if tolerant:
            return []
        raise ValueError(f"{path} cannot be read ({type(e).__name__})") from None
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            ok = isinstance(r, dict) and all(k in r for k in ROW_KEYS)
        except json.JSONDecodeError:
            ok = False
        if not ok:
            if tolerant or i == len(lines):  # the last line has no newline: an append cut short
                break
            raise ValueError(f"{path}, line {i}: not a metrics row (JSON with {', '.join(ROW_KEYS)})")
        rows.append(r)
    return rows


def _replace(path: str, write) -> None:
    """Write ``path`` through a temporary file and rename it into place (never half a file)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w", newline="") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_rows(out: str, rows: list[dict]) -> None:
    """Both metrics files, whole, from ``rows`` (a fresh or resumed run's history)."""
    _replace(os.path.join(out, "metrics.jsonl"), lambda f: f.writelines(json.dumps(r) + "\n" for r in rows))
    _write_csv(out, rows)


def append_row(out: str, rows: list[dict]) -> None:
    """The newest of ``rows`` appended to metrics.jsonl (flushed to disk); metrics.csv rewritten."""
    with open(os.path.join(out, "metrics.jsonl"), "a") as f:
        f.write(json.dumps(rows[-1]) + "\n")
        f.flush()
        os.fsync(f.fileno())
    _write_csv(out, rows)


def _write_csv(out: str, rows: list[dict]) -> None:
    path = os.path.join(out, "metrics.csv")
    if not rows:
        if os.path.exists(path):
            os.remove(path)
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))  # a resumed older run gains columns

    def write(f):
        w = csv.DictWriter(f, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    _replace(path, write)


def remove_run_files(out: str, names: tuple[str, ...] = RUN_FILES) -> None:
    """Everything an earlier run wrote into ``out`` (``--overwrite``), nothing else."""
    for name in names:
        p = os.path.join(out, name)
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p)
        elif os.path.lexists(p):
            os.remove(p)


class RunLock:
    """An exclusive lock on a run directory while one process writes it: ``run.lock`` holds the
    writer's PID, host and start time under an ``flock``, which the kernel releases when the
    process dies, so a lock left by a killed run is detected and taken over."""

    NAME = "run.lock"

    def __init__(self, out: str, log=print):
        self.path = os.path.join(out, self.NAME)
        self.fd = None
        self.created_dir = not os.path.isdir(out)
        import fcntl

        tries = 0
        while True:
            tries += 1
            os.makedirs(out, exist_ok=True)  # again: a refused run may have just removed the folder it made
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except FileNotFoundError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_holder(fd)
                os.close(fd)
                if tries < 5:  # a reader's brief probe (lock_holder) also blocks: look again
                    time.sleep(0.05)
                    continue
                raise TrainingError(f"{out!r} is being written by another gcil-jax process ({holder}): wait for "
                                    "it to finish or stop it, or give another --out") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:  # else the holder removed the file between our open and our lock: retry
                break
            os.close(fd)
        stale = _read_holder(fd)
        if stale != "unknown":
            log(f"note: took over the lock of a run that is gone ({stale})")
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "since": time.strftime("%Y-%m-%d %H:%M:%S")}).encode())
        os.fsync(fd)
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.remove(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)  # closing drops the flock
        self.fd = None
        out = os.path.dirname(self.path)
        if self.created_dir and os.path.isdir(out) and not os.listdir(out):
            os.rmdir(out)  # a run refused before writing anything leaves no empty folder


def lock_holder(out: str) -> str | None:
    """Who holds ``out``'s run lock right now (None: nobody), without taking it."""
    import fcntl

    try:
        fd = os.open(os.path.join(out, RunLock.NAME), os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _read_holder(fd)
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _read_holder(fd: int) -> str:
    try:
        os.lseek(fd, 0, 0)
        d = json.loads(os.read(fd, 4096).decode() or "null")
        return f"pid {d['pid']} on {d['host']}, since {d['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "unknown"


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
