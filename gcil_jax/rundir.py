"""A run directory's files: its config, its metrics rows; errors that stop a run.

    config.json        resolved configuration
    run.json           how the run was made: command lines, package versions, git commit, devices
                       (one entry for the start and one per resume), the demo file's source and hash
    demos.npz          a copy of the --demos file (config.json names it): the run never needs the original
    metrics.jsonl      one row per iteration, appended and flushed as each iteration ends
    metrics.csv        the same rows as a table (rewritten whole, atomically)
    coverage.png       coverage curve (per seed and mean)
    checkpoints/       orbax checkpoints of the full learner state (each with its metrics rows)
    tb/                TensorBoard events (with --tensorboard)
    wandb/             Weights & Biases files (with --wandb offline|online)
    run.lock           held while a process writes the run (its PID and host)
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import shlex
import shutil
import socket
import sys
import time

from gcil_jax.config import Config, upgrade


RUN_INFO = "run.json"
DEMOS_COPY = "demos.npz"


def warn(msg: str) -> None:
    """A warning or note for the user, on stderr (the default ``log`` of readers of runs)."""
    print(msg, file=sys.stderr, flush=True)


class TrainingError(RuntimeError):
    """A run cannot go on (diverged, bad resume directory, ...); the message says why."""


ROW_KEYS = ("iteration", "env_steps", "coverage")


# Everything a run writes into its folder (``--overwrite`` removes exactly these).
RUN_FILES = ("config.json", "run.json", "demos.npz", "metrics.jsonl", "metrics.csv", "coverage.png", "coverage_map.png", "disc_map.png",
             "checkpoints", "tb", "wandb", "damaged_checkpoints")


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
        cfg = Config.from_dict(d)
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as e:
        raise TrainingError(f"{cfg_path!r} is not a gcil-jax config: {e}") from None
    if cfg.demos == DEMOS_COPY:  # the run's own copy of its demo file, wherever the run directory now is
        cfg = dataclasses.replace(cfg, demos=os.path.join(run_dir, DEMOS_COPY))
    return cfg


def store_demos(out: str, cfg: Config, env=None) -> Config:
    """``cfg`` as config.json records it: a ``--demos`` file (or ``minari:`` dataset, as a demo
    file) is copied into the run directory (``demos.npz``, written whole or not at all) and
    config.json names that copy."""
    if not cfg.demos:
        return cfg
    dst = os.path.join(out, DEMOS_COPY)
    from gcil_jax import demos as dm

    if cfg.demos.startswith(dm.MINARI):
        dm.write_arrays(dst, dm.read_arrays(cfg.demos, env))
    elif os.path.abspath(cfg.demos) != os.path.abspath(dst):
        shutil.copyfile(cfg.demos, dst + ".tmp")
        os.replace(dst + ".tmp", dst)
    return dataclasses.replace(cfg, demos=DEMOS_COPY)


def file_sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _git_commit() -> dict | None:
    """The commit of the gcil-jax source tree, when it is a git checkout (None for an installed wheel)."""
    import subprocess

    src = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "-C", src, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", src, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}


def provenance(devices: list | None = None) -> dict:
    """Where and with what a run (or one resume of it) ran."""
    import platform
    from importlib import metadata

    def version(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    import jax

    used = devices if devices is not None else jax.local_devices()[:1]
    return {"at": time.strftime("%Y-%m-%d %H:%M:%S %z"),
            "command": " ".join(shlex.quote(x) for x in [os.path.basename(sys.argv[0]) or "python"] + sys.argv[1:]),
            "cwd": os.getcwd(), "host": socket.gethostname(), "python": platform.python_version(),
            "versions": {n: version(n) for n in ("gcil-jax", "jax", "jaxlib", "flax", "optax", "mujoco", "mujoco-mjx",
                                                 "orbax-checkpoint", "gymnasium-robotics")},
            "git": _git_commit(),
            "devices": {"platform": used[0].platform, "kind": used[0].device_kind, "count": len(used),
                        "visible": jax.device_count()}}


def write_run_info(out: str, devices: list | None = None, demos_source: str | None = None, resume: bool = False) -> None:
    """``run.json``: the start's provenance (and the demo file's source and SHA-256), one
    more entry under ``resumes`` for each resume."""
    path = os.path.join(out, RUN_INFO)
    info = {}
    if resume and os.path.exists(path):
        try:
            with open(path, encoding="utf-8") as f:
                info = json.load(f)
        except (OSError, ValueError):
            info = {}
    now = provenance(devices)
    if not info:  # a fresh run (or the first resume of a run made before run.json existed: start unknown)
        info = {"gcil_jax_run": 1, "started": None if resume else now, "resumes": []}
    if resume:
        info.setdefault("resumes", []).append(now)
    copy = os.path.join(out, DEMOS_COPY)
    if demos_source and "demos" not in info and os.path.exists(copy):
        info["demos"] = {"source": demos_source if demos_source.startswith("minari:") else os.path.abspath(demos_source), "stored": DEMOS_COPY, "sha256": file_sha256(copy)}
    _replace(path, lambda f: json.dump(info, f, indent=2))
