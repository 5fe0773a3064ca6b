"""The fused chunk: compiles once, seeds are independent, resume equals an uninterrupted run."""
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import close_at_scale, tiny
from gcil_jax import sharding
from gcil_jax import train as tr
from gcil_jax.driver import TrainingError, run

TIMING = {"wall_time", "env_steps_per_s", "updates_per_s", "eval_s"}


def test_chunk_compiles_once_and_counts_steps(env, demos):
    cfg = tiny(algo="bc_her", seeds=2)
    fns = tr.make_train(cfg, env, demos)
    L = fns.init(jnp.arange(2))
    before = tr.TRACE_COUNT["chunk"]
    for _ in range(3):
        L, info = fns.chunk(L)
    assert tr.TRACE_COUNT["chunk"] - before == 1
    steps = 3 * cfg.cycles_per_chunk * cfg.n_envs * env.horizon
    np.testing.assert_array_equal(np.asarray(L.env_steps), [steps, steps])
    np.testing.assert_array_equal(np.asarray(L.updates), [3 * cfg.cycles_per_chunk * cfg.updates_per_cycle] * 2)
    assert int(L.buffer.size[0]) == 3 * cfg.cycles_per_chunk * cfg.n_envs
    assert set(info) >= {"critic_loss", "actor_loss", "bc_loss", "train_success"}
    # the two seeds differ
    assert not np.allclose(np.asarray(L.actor["MLP_0"]["Dense_0"]["kernel"][0]),
                           np.asarray(L.actor["MLP_0"]["Dense_0"]["kernel"][1]))


def test_seed_i_of_a_multi_seed_run_equals_a_single_seed_run(env, demos, tmp_path):
    from gcil_jax import checkpoint as ckpt

    # 3 seeds on 2 devices: padded to 4 (2 per device), the 4th row repeating seed 2
    cfg = tiny(algo="bc_her", seeds=3, devices=2)
    assert len(sharding.seed_devices(cfg)) == 2 and sharding.padded_seeds(cfg) == 4
    multi = tr.make_train(cfg, env, demos)
    single = tr.make_train(tiny(algo="bc_her", seeds=1, seed=2), env, demos)
    Lm, Ls = multi.init(jnp.arange(3)), single.init(jnp.arange(2, 3))
    assert Lm.env_steps.shape == (4,) and Lm.env_steps.sharding.device_set == set(jax.devices()[:2])
    for _ in range(2):
        Lm, info = multi.chunk(Lm)
        Ls, _ = single.chunk(Ls)
    assert all(np.shape(v)[0] == 3 for v in jax.tree.leaves(info))  # outputs: the real seeds only
    for a, b in zip(jax.tree.leaves(Lm), jax.tree.leaves(Ls)):
        close_at_scale(np.asarray(a[2]), np.asarray(b[0]))
    cov = np.asarray(multi.evaluate(Lm))
    assert cov.shape == (3,)
    np.testing.assert_allclose(cov[2], np.asarray(single.evaluate(Ls))[0])
    assert multi.evaluate_goals(Lm).shape[0] == 3 and all(v.shape == (3,) for v in multi.evaluate_metrics(Lm).values())
    # a checkpoint holds the 3 real seeds: it restores padded again, or unpadded on one device
    mgr = ckpt.manager(str(tmp_path / "ck"))
    ckpt.save(mgr, 1, Lm, {}, seeds=3)
    again, _ = ckpt.restore(mgr, multi.init(jnp.arange(3)), seeds=3)
    one_dev = tr.make_train(dataclasses.replace(cfg, devices=1), env, demos)
    moved, _ = ckpt.restore(mgr, one_dev.init(jnp.arange(3)), seeds=3)
    # a checkpoint of another seed count is refused, naming the leaf
    with pytest.raises(ValueError, match=r"has shape \(3,.*needs \(2,"):
        ckpt.restore(mgr, multi.init(jnp.arange(3)), seeds=2)
    mgr.close()
    assert moved.env_steps.shape == (3,) and again.env_steps.sharding.device_set == set(jax.devices()[:2])
    for a, r, m in zip(jax.tree.leaves(Lm), jax.tree.leaves(again), jax.tree.leaves(moved)):
        a, r, m = np.asarray(a), np.asarray(r), np.asarray(m)
        np.testing.assert_array_equal(r[:3], a[:3])
        np.testing.assert_array_equal(r[3], a[2])
        np.testing.assert_array_equal(m, a[:3])


def test_seeds_split_over_two_devices_equal_the_unsplit_run(env, demos):
    cfg = tiny(algo="goalgail", seeds=2)
    split, whole = tr.make_train(cfg, env, demos), tr.make_train(dataclasses.replace(cfg, devices=1), env, demos)
    assert len(sharding.seed_devices(cfg)) == 2 and len(jax.devices()) >= 2
    Ls, Lw = split.init(jnp.arange(2)), whole.init(jnp.arange(2))
    assert Ls.env_steps.sharding.device_set == set(jax.devices()[:2])
    for _ in range(2):
        Ls, info_s = split.chunk(Ls)
        Lw, info_w = whole.chunk(Lw)
    for a, b in zip(jax.tree.leaves(Ls), jax.tree.leaves(Lw)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.asarray(split.evaluate(Ls)), np.asarray(whole.evaluate(Lw)))
    assert not np.allclose(np.asarray(Ls.actor["MLP_0"]["Dense_0"]["kernel"][0]),
                           np.asarray(Ls.actor["MLP_0"]["Dense_0"]["kernel"][1]))  # still two seeds
    with pytest.raises(ValueError, match="more than --seeds 1"):
        sharding.seed_devices(dataclasses.replace(cfg, seeds=1, devices=2))
    with pytest.raises(ValueError, match="this machine has"):
        sharding.seed_devices(dataclasses.replace(cfg, devices=len(jax.local_devices()) + 1))
    assert sharding.padded_seeds(dataclasses.replace(cfg, seeds=3, devices=1)) == 3
    assert [sharding.padded_seeds(dataclasses.replace(cfg, seeds=n, devices=2)) for n in (2, 3, 5)] == [2, 4, 6]
    assert len(sharding.seed_devices(dataclasses.replace(cfg, seeds=1))) == 1  # automatic: never more than the seeds


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def _ckpt_steps(run_dir):
    return sorted(int(n) for n in os.listdir(run_dir / "checkpoints") if n.isdigit())


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    cfg = tiny(algo="her", seeds=2)
    full = run(cfg, str(tmp_path / "full"), progress=False, plot=False, log=lambda s: None)
    assert full.status == "done" and len(full.rows) == 2
    part = run(cfg, str(tmp_path / "part"), max_iters=1, progress=False, plot=False, log=lambda s: None)
    assert part.status == "stopped" and len(part.rows) == 1
    same_split = []
    resumed = run(cfg, str(tmp_path / "part"), resume=True, progress=True, plot=False, log=same_split.append)  # the bar too
    assert not [m for m in same_split if "device" in m and "note" in m]
    assert _strip(resumed.rows) == _strip(full.rows)
    with open(tmp_path / "part" / "metrics.jsonl") as f:
        assert len(f.readlines()) == 2
    for a, b in zip(jax.tree.leaves(full.learner), jax.tree.leaves(resumed.learner)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # interrupted mid-iteration (after chunk 3 of 4: the partial iteration's infos go into the
    # checkpoint), then resumed: the same rows and the same learner as the uninterrupted run
    from gcil_jax import driver

    real_progress = driver._progress

    class InterruptAfter3(real_progress):
        def advance(self, learner, info):
            super().advance(learner, info)
            self.n = getattr(self, "n", 0) + 1
            if self.n == 3:
                signal.raise_signal(signal.SIGINT)  # the driver's handler: stop at this chunk boundary

    driver._progress = InterruptAfter3
    try:
        cut = run(cfg, str(tmp_path / "cut"), progress=False, plot=False, log=lambda s: None)
    finally:
        driver._progress = real_progress
    assert cut.status == "interrupted" and len(cut.rows) == 1
    assert _ckpt_steps(tmp_path / "cut")[-1] == 3  # the mid-iteration checkpoint
    cont = run(cfg, str(tmp_path / "cut"), resume=True, progress=False, plot=False, log=lambda s: None)
    assert _strip(cont.rows) == _strip(full.rows)
    for a, b in zip(jax.tree.leaves(full.learner), jax.tree.leaves(cont.learner)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the split run's checkpoint continues on one device (as on another machine), up to float rounding
    assert len(sharding.seed_devices(cfg)) == 2
    run(cfg, str(tmp_path / "moved"), max_iters=1, progress=False, plot=False, log=lambda s: None)
    moved_log = []
    moved = run(dataclasses.replace(cfg, devices=1), str(tmp_path / "moved"), resume=True, progress=False,
                plot=False, log=moved_log.append)
    assert [m for m in moved_log if "split over 2 devices and continues over 1" in m]
    assert [m for m in moved_log if m.startswith("compiled chunk") and m.endswith("2 seeds on 1 device)")]
    assert moved.learner.env_steps.sharding.device_set == {jax.devices()[0]}
    saved = (tmp_path / "moved" / "config.json").read_text()
    with pytest.raises(ValueError, match="this machine has"):
        run(dataclasses.replace(cfg, devices=len(jax.local_devices()) + 1), str(tmp_path / "moved"), resume=True,
            progress=False, plot=False, log=lambda s: None)
    assert (tmp_path / "moved" / "config.json").read_text() == saved  # left as it was
    for a, b in zip(jax.tree.leaves(full.learner), jax.tree.leaves(moved.learner)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)
    # a non-finite loss stops the run and keeps the last good checkpoint
    bad = tiny(algo="her", seeds=2, critic_lr=1e30, total_steps=3 * 2 * 2 * 2 * 300)
    with pytest.raises(TrainingError, match=r"non-finite .* at iteration 3; stopped\. The newest checkpoint, "
                                             r"iteration 2 \(step 4 in "):
        run(bad, str(tmp_path / "part"), resume=True, progress=False, plot=False, log=lambda s: None)
    assert _ckpt_steps(tmp_path / "part")[-1] == 4  # iteration 2 x 2 chunks
    # diverged before the first checkpoint: the message says there is none
    with pytest.raises(TrainingError, match="at iteration 1; stopped before any checkpoint was saved"):
        run(bad, str(tmp_path / "diverged"), progress=False, plot=False, log=lambda s: None)
    assert not (tmp_path / "diverged" / "checkpoints").exists() or not os.listdir(tmp_path / "diverged" / "checkpoints")
    # a fresh run into a directory holding another run is refused (nothing touched) unless overwrite
    saved = (tmp_path / "full" / "config.json").read_text()
    with pytest.raises(TrainingError, match="already holds a run"):
        run(dataclasses.replace(cfg, seed=5), str(tmp_path / "full"), progress=False, plot=False, log=lambda s: None)
    assert (tmp_path / "full" / "config.json").read_text() == saved
    again = run(dataclasses.replace(cfg, seed=5), str(tmp_path / "full"), max_iters=1, overwrite=True,
                progress=False, plot=False, log=lambda s: None)
    assert again.status == "stopped" and len(again.rows) == 1
    assert _ckpt_steps(tmp_path / "full") == [2]  # the old run's 2 and 4 gone, the new run's 2 written
    with open(tmp_path / "full" / "metrics.jsonl") as f:
        assert len(f.readlines()) == 1
    assert json.loads((tmp_path / "full" / "config.json").read_text())["seed"] == 5


def test_resume_of_seeds_padded_to_fill_the_devices(tmp_path):
    # 3 seeds over 2 devices run as 4 rows (the last repeated); the checkpoint holds the 3 real
    # ones, and resuming pads them again: the same rows and learner as the uninterrupted run
    cfg = tiny(algo="bc_her", seeds=3, devices=2)  # test_seed_i's program (one persistent-cache entry)
    assert sharding.padded_seeds(cfg) == 4
    full = run(cfg, str(tmp_path / "full"), progress=False, plot=False, log=lambda s: None)
    run(cfg, str(tmp_path / "part"), max_iters=1, progress=False, plot=False, log=lambda s: None)
    resumed = run(cfg, str(tmp_path / "part"), resume=True, progress=False, plot=False, log=lambda s: None)
    assert resumed.status == "done" and _strip(resumed.rows) == _strip(full.rows)
    for a, b in zip(jax.tree.leaves(full.learner), jax.tree.leaves(resumed.learner)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_sigint_saves_a_checkpoint_and_resume_continues(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "gcil_jax.cli", "train", "--algo", "her", "--hidden", "16,16",
            "--n-envs", "2", "--updates-per-cycle", "2", "--cycles-per-chunk", "2", "--chunks-per-iter", "2",
            "--batch-size", "16", "--total-steps", str(40 * 2400), "--out", str(out), "--no-progress",
            "--buffer-episodes", "8", "--lr-decay", "none"]  # constant rates: the resume's other total shares the compile
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    t0 = time.time()
    while not (out / "metrics.jsonl").exists() and time.time() - t0 < 600:  # start-up is slow on a busy machine
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    text, _ = p.communicate(timeout=120)
    assert p.returncode == 130, text
    assert "Traceback" not in text and "--resume" in text
    with open(out / "metrics.jsonl") as f:
        done = len(f.readlines())
    assert 1 <= done < 40
    r = subprocess.run([sys.executable, "-m", "gcil_jax.cli", "train", "--resume", str(out), "--no-progress",
                        "--total-steps", str((done + 1) * 2400)], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"iteration {done + 1}/{done + 1}: {(done + 1) * 2400:,} env steps" in r.stdout  # --no-progress: a line per evaluation
    rows = [json.loads(x) for x in open(out / "metrics.jsonl")]
    assert [x["iteration"] for x in rows] == list(range(1, done + 2))
    assert rows[-1]["env_steps"] == (done + 1) * 2400


@pytest.mark.parametrize("polyak", [0.0, 1.0])
def test_polyak_targets(env, polyak):
    fns = tr.make_train(tiny(algo="her", polyak=polyak), env, None)
    L0 = fns.init(jnp.arange(1))
    init_target = jax.tree.map(np.asarray, L0.target_critic)
    L, _ = fns.chunk(L0)
    for t, o, i in zip(jax.tree.leaves(L.target_critic), jax.tree.leaves(L.critic), jax.tree.leaves(init_target)):
        if polyak == 0.0:  # targets follow the online network exactly
            np.testing.assert_array_equal(np.asarray(t), np.asarray(o))
        else:  # polyak 1: targets never move
            np.testing.assert_array_equal(np.asarray(t), i)


def test_sample_window_caps_what_the_agent_buffer_samples(env, demos):
    fns = tr.make_train(tiny(algo="her", full_episodes=True, sample_window=7), env, demos)
    L, _ = fns.chunk(fns.init(jnp.arange(1)))
    n = int(L.buffer.size[0])
    assert n > 0 and np.all(np.asarray(L.buffer.length[0])[:n] == 7)  # all T steps kept, then capped at 7
    from gcil_jax.envs.four_rooms import FourRooms

    near = FourRooms(walls=env.walls, success_dist=16.0)  # wide goals: some episodes end within the window
    fns = tr.make_train(tiny(algo="her", sample_window=7), near, demos)
    L, _ = fns.chunk(fns.init(jnp.arange(1)))
    n = int(L.buffer.size[0])
    lengths = np.asarray(L.buffer.length[0])[:n]
    # NumPy oracle from the stored trajectories: cut at the first success + 1 (else T), then capped at 7
    ag, goal = np.asarray(L.buffer.ag[0])[:n], np.asarray(L.buffer.goal[0])[:n]
    hit = np.linalg.norm(ag[:, 1:] - goal[:, None], axis=-1) < near.success_dist
    cut = np.where(hit.any(1), hit.argmax(1) + 1, near.horizon)
    np.testing.assert_array_equal(lengths, np.minimum(cut, 7))
    assert (cut < 7).any() and (cut > 7).any()  # both the success cut and the window cap are exercised


def test_coverage_within_the_authors_steps_against_a_numpy_first_success(env, demos):
    import dataclasses

    from gcil_jax.envs.four_rooms import FourRooms
    from gcil_jax.demos import collect_episodes

    cfg = tiny(algo="her")
    fns = tr.make_train(cfg, env, demos)
    L, _ = fns.chunk(fns.init(jnp.arange(1)))
    # the evaluation's rollouts (its key), the first success read from the trajectory in NumPy
    one = jax.tree.map(lambda x: x[0], L)
    goals = env.eval_goals()
    eps, _ = collect_episodes(env, lambda o, g, k: fns.policy(one, o, g), jax.random.fold_in(L.key[0], 7),
                              goals.shape[0], goals)
    hit = np.linalg.norm(np.asarray(eps.ag)[:, 1:] - np.asarray(goals)[:, None], axis=-1) < env.success_dist
    first = np.where(hit.any(1), hit.argmax(1), env.horizon)  # index of the first transition at the goal
    assert (first < env.horizon).any()  # some evaluation goals lie next to the start
    k = int(first[first < env.horizon].max()) + 1  # the last success falls on the k-th step exactly

    @dataclasses.dataclass(frozen=True)
    class Short(FourRooms):
        authors_eval_steps: int = k

    m = {name: float(v[0]) for name, v in tr.make_train(cfg, Short(walls=env.walls), demos).evaluate_metrics(L).items()}
    assert m["coverage"] == pytest.approx(np.mean(first < env.horizon))
    assert m[f"coverage_{k}"] == pytest.approx(np.mean(first < k))
    assert m[f"coverage_{k}"] == pytest.approx(m["coverage"])  # every success by step k, the last at k


def test_demo_q_metrics_against_a_per_transition_loop(env, demos):
    """demo_q_prefers_policy / demo_q_gap (runs with expert replay or BC) against a loop over
    the demos, each cut to its valid transitions in NumPy; runs without expert actions in the
    batch do not log them."""
    cfg = tiny(algo="goalgail", expert_replay=True)
    fns = tr.make_train(cfg, env, demos)
    L, _ = fns.chunk(fns.init(jnp.arange(2)))
    m = fns.evaluate_metrics(L)
    assert "demo_q_prefers_policy" not in fns_keys(tr.make_train(tiny(algo="her"), env, demos), L)
    # every demo cut to its valid transitions, then all of them stacked into one batch per seed
    lengths = [int(n) for n in np.asarray(demos.length)]
    obs = np.concatenate([np.asarray(demos.obs[i, :n]) for i, n in enumerate(lengths)])
    act = np.concatenate([np.asarray(demos.actions[i, :n]) for i, n in enumerate(lengths)])
    goal = np.concatenate([np.repeat(np.asarray(demos.goal[i])[None], n, 0) for i, n in enumerate(lengths)])
    for s in range(2):
        one = jax.tree.map(lambda x: x[s], L)
        o, g = one.norm(obs, goal, fns.nets.norm_clip)
        q_e = np.asarray(fns.nets.critic(one.critic, o, g, act))
        q_pi = np.asarray(fns.nets.critic(one.critic, o, g, fns.nets.actor(one.actor, o, g)))
        prefer, gap = q_pi > q_e, q_e - q_pi
        assert 0.0 < np.mean(prefer) < 1.0
        assert float(m["demo_q_prefers_policy"][s]) == pytest.approx(np.mean(prefer), abs=1e-6)
        assert float(m["demo_q_gap"][s]) == pytest.approx(np.mean(gap), rel=1e-4, abs=1e-6)


def fns_keys(fns, L):
    return set(fns.evaluate_metrics(L))


def test_seed_split_on_four_devices_uses_the_fewest_that_give_the_smallest_share():
    """On a 4-device process (a subprocess: this one has 2): (seeds, --devices) -> (devices used,
    padded seed axis), worked out by hand; no device is left holding only repeated seeds."""
    code = ("import dataclasses, json; from gcil_jax import sharding as tr; from gcil_jax.config import Config; "
            "print(json.dumps([[len(tr.seed_devices(Config(seeds=n, devices=d))), tr.padded_seeds(Config(seeds=n, devices=d))]"
            " for n, d in ((4, 3), (5, 4), (3, 0), (5, 0), (4, 0), (6, 4), (7, 0), (2, 1))]))")
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": "4"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got == [[2, 4], [3, 6], [3, 3], [3, 6], [4, 4], [3, 6], [4, 8], [1, 2]]
