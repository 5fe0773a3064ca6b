"""One MuJoCo model, two ways to step it from inside a jitted program.

* ``mjx``: batched :mod:`mujoco.mjx` on the default JAX device (the accelerator path).
* ``mujoco``: C MuJoCo through :func:`mujoco.rollout` (multi-threaded over the batch),
  called from the jitted loop with :func:`jax.pure_callback`.  On a CPU this is far faster
  than MJX, which is built for wide accelerators.

Both step the same ``MjModel`` from the same state and control, so a task written against
:class:`Physics` gets the same observations either way.  State is carried as plain arrays
``(qpos, qvel)``; nothing else is kept between control steps, which is why checkpoints,
seeds and ``vmap`` work unchanged.  Under ``vmap`` the callback receives the whole batch
(``vmap_method="expand_dims"``) and rolls it out in one call.
"""
from __future__ import annotations

import os
import threading
from math import prod

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np

BACKENDS = ("mjx", "mujoco")
_C_STEP_LOCK = threading.Lock()


def default_backend() -> str:
    """``mjx`` on an accelerator, ``mujoco`` (C, via callback) on a CPU."""
    return "mujoco" if jax.default_backend() == "cpu" else "mjx"


class Physics:
    """Steps ``(qpos, qvel, ctrl) -> (qpos, qvel)`` over ``n_substeps`` MuJoCo steps."""

    def __init__(self, xml: str, n_substeps: int, backend: str | None = None, nthread: int | None = None):
        backend = backend or default_backend()
        if backend not in BACKENDS:
            raise ValueError(f"unknown physics backend {backend!r}; choose from {', '.join(BACKENDS)}")
        self.backend = backend
        self.model = mujoco.MjModel.from_xml_string(xml)
        m = self.model
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self.n_substeps = int(n_substeps)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        nstate = mujoco.mj_stateSize(m, self._spec)
        if nstate != 1 + self.nq + self.nv:  # time, qpos, qvel: no act, mocap or plugin state
            raise ValueError("Physics supports models whose full state is (time, qpos, qvel) only")
        if backend == "mjx":
            from mujoco import mjx

            self._mjx = mjx
            self._mx = mjx.put_model(m)
            self._d0 = mjx.make_data(self._mx)
        else:
            self._nthread = nthread or max(1, min(os.cpu_count() or 1, 8))
            self._datas = [mujoco.MjData(m) for _ in range(self._nthread)]
            self._rollout = mujoco.rollout.Rollout(nthread=self._nthread)
        self._bufs: dict[int, tuple] = {}

    # ------------------------------------------------------------------ single env
    def step(self, qpos: jax.Array, qvel: jax.Array, ctrl: jax.Array) -> tuple[jax.Array, jax.Array]:
        """One control step for one environment (``vmap`` it for a batch)."""
        if self.backend == "mjx":
            d = self._d0.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
            d = jax.lax.fori_loop(0, self.n_substeps, lambda _, d: self._mjx.step(self._mx, d), d)
            return d.qpos.astype(jnp.float32), d.qvel.astype(jnp.float32)
        shapes = (jax.ShapeDtypeStruct(qpos.shape, jnp.float32), jax.ShapeDtypeStruct(qvel.shape, jnp.float32))
        return jax.pure_callback(self._c_step, shapes, qpos, qvel, ctrl, vmap_method="expand_dims")

    # ------------------------------------------------------------------ host side
    def _buffers(self, b: int):
        """Per-batch-size inputs and outputs for ``rollout(skip_checks=True)`` (reused)."""
        buf = self._bufs.get(b)
        if buf is None:
            n = self.n_substeps
            buf = ([self.model] * b, np.zeros((b, 1 + self.nq + self.nv)), np.zeros((b, n, self.nu)),
                   np.empty((b, n, 1 + self.nq + self.nv)), np.empty((b, n, self.model.nsensordata)))
            self._bufs[b] = buf
        return buf

    def _c_step(self, qpos, qvel, ctrl):
        # A run whose seeds are split over several devices calls this from one thread per
        # device; the buffers and MjData below are shared, so one batch at a time.
        with _C_STEP_LOCK:
            return self._c_step_locked(qpos, qvel, ctrl)

    def _c_step_locked(self, qpos, qvel, ctrl):
        qpos, qvel, ctrl = np.asarray(qpos), np.asarray(qvel), np.asarray(ctrl)
        lead = np.broadcast_shapes(qpos.shape[:-1], qvel.shape[:-1], ctrl.shape[:-1])
        b = prod(lead)
        models, state, control, out, sens = self._buffers(b)
        state[:, 1:1 + self.nq] = np.broadcast_to(qpos, lead + (self.nq,)).reshape(b, self.nq)
        state[:, 1 + self.nq:] = np.broadcast_to(qvel, lead + (self.nv,)).reshape(b, self.nv)
        control[:] = np.broadcast_to(ctrl, lead + (self.nu,)).reshape(b, 1, self.nu)
        # shapes, dtypes and contiguity are guaranteed above, so the wrapper's checks are skipped
        self._rollout.rollout(models, self._datas, state, control, skip_checks=True, nstep=self.n_substeps,
                              control_spec=mujoco.mjtState.mjSTATE_CTRL.value, state=out, sensordata=sens)
        last = out[:, -1]
        q = last[:, 1:1 + self.nq].reshape(lead + (self.nq,)).astype(np.float32)
        v = last[:, 1 + self.nq:].reshape(lead + (self.nv,)).astype(np.float32)
        return q, v

    def step_numpy(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray):
        """Host-side batched step with C MuJoCo (any backend; the tests' reference)."""
        if not hasattr(self, "_rollout"):
            self._nthread = 1
            self._datas = [mujoco.MjData(self.model)]
            self._rollout = mujoco.rollout.Rollout(nthread=1)
        return self._c_step(qpos, qvel, ctrl)
