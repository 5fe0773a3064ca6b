"""Several processes: the seed axis over two local CPU processes (jax.distributed, gloo) logs
what one process with two devices logs, and its checkpoints resume on one process."""
import dataclasses
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from conftest import tiny
from gcil_jax import distributed

TIMING = {"wall_time", "env_steps_per_s", "updates_per_s", "eval_s"}
CFG = tiny(algo="goalgail", seeds=2, devices=2, recipe="tuned")  # a recipe name the file may carry
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _rows(out):
    with open(os.path.join(out, "metrics.jsonl")) as f:
        return [json.loads(line) for line in f]


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for k in set(y) - TIMING:
            np.testing.assert_allclose(x[k], y[k], rtol=1e-6, atol=1e-7, err_msg=k)


def test_two_processes_log_what_one_process_logs_and_resume_on_one(tmp_path):
    from gcil_jax.driver import load_run_config, run

    from gcil_jax.recipes import to_toml

    toml = tmp_path / "tiny.toml"  # the whole config: the processes train exactly CFG
    toml.write_text(to_toml(CFG))
    multi = str(tmp_path / "multi")
    port = _free_port()
    env = dict(os.environ, JAX_NUM_CPU_DEVICES="1", GCIL_JAX_TRACEBACK="1")  # one device per process
    procs = [subprocess.Popen([sys.executable, "-m", "gcil_jax.cli", "train", "--config", str(toml), "--no-progress",
                               "--out", multi,
                               "--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id", str(i)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert "iteration 2/2" in outs[0] and "iteration" not in outs[1]  # process 0 alone logs
    assert not os.path.exists(os.path.join(multi, "run.lock"))
    # one process, two devices, uninterrupted for twice as long: the same split, the same numbers
    single = str(tmp_path / "single")
    longer = dict(total_steps=2 * CFG.total_steps)
    run(dataclasses.replace(CFG, **longer), single, progress=False, log=lambda m: None, plot=False)
    _same(_rows(multi), _rows(single)[:2])
    # the two-process run's checkpoint holds every row: it continues on one process as the
    # uninterrupted run went on
    run(dataclasses.replace(load_run_config(multi), **longer), multi, resume=True, progress=False,
        log=lambda m: None, plot=False)
    _same(_rows(multi), _rows(single))
    assert len(_rows(multi)) == 4


def test_a_partial_process_spec_is_refused():
    with pytest.raises(ValueError, match="together"):
        distributed.initialize(num_processes=2)
    with pytest.raises(ValueError, match=r"must be in \[0, 2\)"):
        distributed.initialize("localhost:1", 2, 5)
    assert distributed.initialize() is False and not distributed.multi()
