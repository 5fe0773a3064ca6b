"""One MuJoCo model, two ways to step it from inside a jitted program.

* ``mjx``: batched :mod:`mujoco.mjx` on the default JAX device (the accelerator path).
* ``mujoco``: C MuJoCo through :func:`mujoco.rollout` (multi-threaded over the batch),
  called from the jitted loop with :func:`jax.pure_callback`.  On a CPU this is far faster
  than MJX, which is built for wide accelerators.

Both step the same ``MjModel`` from the same state and control, so a task written against
:class:`Physics` gets the same observations either way.  State is carried as plain arrays
``(qpos, qvel)``; nothing else is kept between control steps, which is why checkpoints,
seeds and ``vmap`` work unchanged (a model whose solver warm-starts from the previous step
would carry hidden state: the Fetch scenes turn it off).  The control of a step is the
actuators' ``ctrl`` and, for a model with mocap bodies, their target positions and
quaternions (``mocap``), held over the step's substeps.  :meth:`Physics.step_sensed` also
returns the model's sensors as MuJoCo computed them at the start of the last substep, which is
what ``MjData`` holds after ``mj_step`` (the kinematics gymnasium-robotics observes).  Under
``vmap`` the callback receives the whole batch (``vmap_method="expand_dims"``) and rolls it
out in one call.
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
    """Steps ``(qpos, qvel, ctrl[, mocap]) -> (qpos, qvel)`` over ``n_substeps`` MuJoCo steps.

    ``model`` is MJCF text or a compiled ``MjModel`` (which this object then owns)."""

    def __init__(self, model: "str | mujoco.MjModel", n_substeps: int, backend: str | None = None,
                 nthread: int | None = None):
        backend = backend or default_backend()
        if backend not in BACKENDS:
            raise ValueError(f"unknown physics backend {backend!r}; choose from {', '.join(BACKENDS)}")
        self.backend = backend
        self.model = mujoco.MjModel.from_xml_string(model) if isinstance(model, str) else model
        m = self.model
        self.nq, self.nv, self.nu, self.nmocap, self.nsensor = m.nq, m.nv, m.nu, m.nmocap, m.nsensordata
        self.n_substeps = int(n_substeps)
        self._control_spec = mujoco.mjtState.mjSTATE_CTRL
        if self.nmocap:
            self._control_spec |= mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
        self._control_spec = int(self._control_spec)
        self.ncontrol = mujoco.mj_stateSize(m, self._control_spec)  # nu + 7 nmocap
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
    def step(self, qpos: jax.Array, qvel: jax.Array, ctrl: jax.Array, mocap: jax.Array | None = None
             ) -> tuple[jax.Array, jax.Array]:
        """One control step for one environment (``vmap`` it for a batch)."""
        return self.step_sensed(qpos, qvel, ctrl, mocap)[:2]

    def step_sensed(self, qpos: jax.Array, qvel: jax.Array, ctrl: jax.Array, mocap: jax.Array | None = None
                    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """One control step: ``(qpos, qvel, sensordata)``, the sensors read at the start of the
        last substep.  ``mocap``: ``(nmocap * 7,)`` target positions then quaternions."""
        if self.nmocap and mocap is None:
            raise ValueError("this model has mocap bodies: step needs their targets (mocap)")
        control = ctrl if not self.nmocap else jnp.concatenate([ctrl, mocap])
        if self.backend == "mjx":
            d = self._d0.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
            if self.nmocap:
                k = 3 * self.nmocap
                d = d.replace(mocap_pos=mocap[:k].reshape(self.nmocap, 3), mocap_quat=mocap[k:].reshape(self.nmocap, 4))
            d = jax.lax.fori_loop(0, self.n_substeps, lambda _, d: self._mjx.step(self._mx, d), d)
            return d.qpos.astype(jnp.float32), d.qvel.astype(jnp.float32), d.sensordata.astype(jnp.float32)
        f32 = lambda n: jax.ShapeDtypeStruct(qpos.shape[:-1] + (n,), jnp.float32)  # noqa: E731
        return jax.pure_callback(self._c_step, (f32(self.nq), f32(self.nv), f32(self.nsensor)), qpos, qvel, control,
                                 vmap_method="expand_dims")

    # ------------------------------------------------------------------ host side
    def _buffers(self, b: int):
        """Per-batch-size inputs and outputs for ``rollout(skip_checks=True)`` (reused)."""
        buf = self._bufs.get(b)
        if buf is None:
            n = self.n_substeps
            buf = ([self.model] * b, np.zeros((b, 1 + self.nq + self.nv)), np.zeros((b, n, self.ncontrol)),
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
        control[:] = np.broadcast_to(ctrl, lead + (self.ncontrol,)).reshape(b, 1, self.ncontrol)
        # shapes, dtypes and contiguity are guaranteed above, so the wrapper's checks are skipped
        self._rollout.rollout(models, self._datas, state, control, skip_checks=True, nstep=self.n_substeps,
                              control_spec=self._control_spec, state=out, sensordata=sens)
        last = out[:, -1]
        q = last[:, 1:1 + self.nq].reshape(lead + (self.nq,)).astype(np.float32)
        v = last[:, 1 + self.nq:].reshape(lead + (self.nv,)).astype(np.float32)
        return q, v, sens[:, -1].reshape(lead + (self.nsensor,)).astype(np.float32)

    def step_numpy(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, mocap: np.ndarray | None = None):
        """Host-side batched step with C MuJoCo (any backend; the tests' reference):
        ``(qpos, qvel, sensordata)``."""
        if not hasattr(self, "_rollout"):
            self._nthread = 1
            self._datas = [mujoco.MjData(self.model)]
            self._rollout = mujoco.rollout.Rollout(nthread=1)
        control = ctrl if mocap is None else np.concatenate([ctrl, mocap], -1)
        return self._c_step(qpos, qvel, control)
