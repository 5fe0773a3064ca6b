"""Pointmass Block Pusher (goalGAIL paper, section 5; geometry from REFERENCE.md).

A point agent (radius 0.1) and a square block (half-size 0.3) in the plane, simulated by
MuJoCo (``envs/assets/block_pusher.xml``) on either backend of :class:`envs.physics.Physics`.
The agent starts at ``(0, 0)``, the block at ``(1, 0)``.  An action ``a in [-1, 1]^2`` moves
the agent's position-servo target by ``0.2 * a`` from where the agent is (the same
delta-position control as Four Rooms); the block has no actuator and strong damping, so it
moves only while pushed.

* Observation (6): agent x, y, block x, y, block velocity x, y.
* Goal (4): block x, y, agent x, y, uniform in ``[-1, 1]^4`` among the *feasible* goals
  (the agent's goal outside the block's goal square).
* Training success: 4-D distance below 0.3.  Coverage (evaluation): the block within 0.3
  of its goal position at any step, over 300 fixed uniform goals.
* T = 100, discount 0.99.

Two dynamics (``dynamics=``, CLI ``--pusher-dynamics``); ``"authors"`` is the default,
``"light"`` was the default before 2026-12-15 (runs whose config.json lacks the field load as light):

* ``"light"`` (``block_pusher.xml``): agent mass 1, servo kp 400 / kv 40, block mass 1
  with damping 20.  In free space a full action moves the agent about 0.13 of its 0.2 target
  per step; a full push moves the block about 0.10 per step.
* ``"authors"`` (``block_pusher_authors.xml``): fitted to the authors' simulation
  (``point_pos_block.xml`` of their code, loaded in MuJoCo 4 with ``coordinate="local"``
  removed: 0.1 s RK4 steps repeated until the agent stops, up to 400 per control step; the
  block, of mass 21.6 from its geom density, penetrating a floor with friction 1).  There the
  agent reaches its target exactly in free space and the block creeps about 0.057 per full
  push (0.03 per half push) and stops at once.  The fit (agent mass 0.3, servo critically
  damped at 70 rad/s, block damping 400) reproduces eight scripted action sequences within
  0.03 in agent and block positions, except where the authors' agent squeezes past a
  block corner (0.06 to 0.11).  Simulating their model directly costs 400 RK4 steps per
  control step (about 190 env steps/s for 64 envs on 2 threads), too slow to train on.
"""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax.envs.base import EnvState
from gcil_jax.envs.physics import Physics

# Per dynamics: model file, env version (recorded in demo files, so demos of one dynamics do
# not load into the other), and the expert's push step per unit of block error (the light
# block coasts on; the authors' creeps a quarter of the push) and contact slack (how far the
# agent may sink into the block while pushing and still count as behind it).
_DYNAMICS = {"authors": ("block_pusher_authors.xml", 2, 4.0, 0.08),
             "light": ("block_pusher.xml", 1, 0.6, 0.03)}
DYNAMICS = tuple(_DYNAMICS)
HALF = 0.3  # block half-size
RADIUS = 0.1  # agent radius
REACH = HALF + RADIUS  # centre-to-centre distance at contact along an axis
STEP = 0.2
SUCCESS_DIST = 0.3
START = np.array([0.0, 0.0, 1.0, 0.0], np.float32)  # qpos: agent x, y, block x, y
N_EVAL = 300
MAX_SPEED = 100.0  # bound on the block's velocity for demo-file checks (it moves < 0.2 per step)
EVAL_SEED = 1234


def feasible(goal: jax.Array) -> jax.Array:
    """The agent's goal lies outside the block's goal square (else it cannot be reached)."""
    return jnp.max(jnp.abs(goal[..., 2:] - goal[..., :2]), axis=-1) > REACH + 0.05


class BlockPusher:
    """Pointmass Block Pusher on MuJoCo (``physics="mjx"`` or ``"mujoco"``)."""

    name = "block_pusher"
    VERSION_NOTE = " (block_pusher: version 1 = --pusher-dynamics light, 2 = authors)"
    obs_dim = 6
    goal_dim = 4
    act_dim = 2
    horizon = 100
    gamma = 0.99
    success_dist = SUCCESS_DIST

    def __init__(self, physics: str | None = None, n_substeps: int = 10, dynamics: str = "authors"):
        if dynamics not in _DYNAMICS:
            raise ValueError(f"unknown block pusher dynamics {dynamics!r}; choose from {', '.join(DYNAMICS)}")
        self.dynamics = dynamics
        xml, self.version, self._push_gain, self._contact_slack = _DYNAMICS[dynamics]
        with open(os.path.join(os.path.dirname(__file__), "assets", xml)) as f:
            self.physics = Physics(f.read(), n_substeps=n_substeps, backend=physics)

    def __repr__(self) -> str:
        return f"BlockPusher(physics={self.physics.backend!r}, dynamics={self.dynamics!r})"

    # -- protocol ---------------------------------------------------------------------
    def sample_goal(self, key: jax.Array) -> jax.Array:
        cand = jax.random.uniform(key, (16, 4), minval=-1.0, maxval=1.0)
        ok = feasible(cand)
        return cand[jnp.argmax(ok)]  # the first feasible of 16 (all infeasible: p < 1e-9)

    def _obs(self, qpos, qvel):
        return jnp.concatenate([qpos[:4], qvel[2:4]])

    def reset_to(self, key: jax.Array, goal: jax.Array) -> EnvState:
        del key
        qpos, qvel = jnp.asarray(START), jnp.zeros(4, jnp.float32)
        obs = self._obs(qpos, qvel)
        return EnvState(obs=obs, goal=goal, t=jnp.zeros((), jnp.int32),
                        success=self.is_success(self.achieved_goal(obs), goal), physics=(qpos, qvel))

    def reset(self, key: jax.Array) -> EnvState:
        return self.reset_to(key, self.sample_goal(key))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        qpos, qvel = state.physics
        ctrl = qpos[:2] + STEP * jnp.clip(action, -1.0, 1.0)
        qpos, qvel = self.physics.step(qpos, qvel, ctrl)
        obs = self._obs(qpos, qvel)
        return state.replace(obs=obs, t=state.t + 1, physics=(qpos, qvel),
                             success=state.success | self.is_success(self.achieved_goal(obs), state.goal))

    def achieved_goal(self, obs: jax.Array) -> jax.Array:
        return jnp.concatenate([obs[..., 2:4], obs[..., 0:2]], axis=-1)

    def is_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        return jnp.linalg.norm(achieved - goal, axis=-1) < self.success_dist

    def coverage_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        """Evaluation test: the block (first two goal dims) within 0.3 of its goal."""
        return jnp.linalg.norm(achieved[..., :2] - goal[..., :2], axis=-1) < self.success_dist

    def bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """No walls: agent and block stay within the agent's reach from the start, ``T * 0.2``
        (+ the block's size); block velocities within +-MAX_SPEED."""
        reach = self.horizon * STEP + 2 * REACH
        pos = (np.full(4, -reach, np.float32), np.full(4, reach, np.float32))
        vel = (np.full(2, -MAX_SPEED, np.float32), np.full(2, MAX_SPEED, np.float32))
        return {"obs": (np.concatenate([pos[0], vel[0]]), np.concatenate([pos[1], vel[1]])), "goal": pos}

    def eval_goals(self) -> jax.Array:
        rng = np.random.default_rng(EVAL_SEED)
        goals = rng.uniform(-1.0, 1.0, (4 * N_EVAL, 4)).astype(np.float32)
        ok = np.max(np.abs(goals[:, 2:] - goals[:, :2]), axis=-1) > REACH + 0.05  # feasible(), in NumPy
        return jnp.asarray(goals[ok][:N_EVAL])

    def expert_action(self, obs: jax.Array, goal: jax.Array) -> jax.Array:
        """Push the block along x, then along y, then walk the agent to its goal.

        Pushing along axis ``k`` towards ``s = sign(error)``: get behind the block (first
        sideways clear of it, then along ``k`` past it, then line up), then push, with the
        step shortened to the remaining error.  The final walk goes round the block when
        the straight line would touch it."""
        agent, block = obs[:2], obs[2:4]
        gb, ga = goal[:2], goal[2:]
        err = gb - block
        tol = 0.08
        # push axis: x first; a small x error (left by the y push) waits until y is done
        k = jnp.where((jnp.abs(err[0]) > 2 * tol) | ((jnp.abs(err[0]) > tol) & (jnp.abs(err[1]) <= tol)), 0, 1)
        pushing = jnp.max(jnp.abs(err)) > tol
        s = jnp.where(err[k] >= 0, 1.0, -1.0)
        ek, ej = jax.nn.one_hot(k, 2), jax.nn.one_hot(1 - k, 2)
        a_k, a_j, b_k, b_j = agent @ ek, agent @ ej, block @ ek, block @ ej
        behind_gap = s * (b_k - a_k)  # > REACH when the agent is behind the block
        aligned = jnp.abs(a_j - b_j) < 0.06
        is_behind = behind_gap > REACH - self._contact_slack
        clear_j = jnp.abs(a_j - b_j) > REACH + 0.05
        side = jnp.where(a_j >= b_j, 1.0, -1.0)
        # slow down near the goal (push gain per dynamics, _DYNAMICS)
        push_len = jnp.clip(self._push_gain * jnp.abs(err @ ek), 0.03, STEP)
        t_push = ek * (a_k + s * push_len) + ej * b_j
        t_line = ek * (b_k - s * (REACH + 0.02)) + ej * b_j
        t_past = ek * (b_k - s * (REACH + 0.1)) + ej * a_j
        t_side = ek * a_k + ej * (b_j + side * (REACH + 0.12))
        t_block = jnp.where((is_behind & aligned)[None], t_push,
                            jnp.where(is_behind[None], t_line, jnp.where(clear_j[None], t_past, t_side)))
        # final walk to the agent goal: straight unless the segment passes the block
        t_walk = _detour(agent, ga, block)
        target = jnp.where(pushing, t_block, t_walk)
        delta = (target - agent) / STEP
        return delta / jnp.maximum(1.0, jnp.max(jnp.abs(delta)))


def _detour(agent: jax.Array, goal: jax.Array, block: jax.Array) -> jax.Array:
    """Next waypoint on the shortest path from ``agent`` to ``goal`` around the block.

    The visibility graph of the goal and the four corners of the (inflated) block square
    gives each node its exact distance-to-go (Bellman-Ford, 5 rounds); the agent heads for
    the visible node, farther than 5 cm, that minimises hop + distance-to-go.  The
    distance-to-go falls at every hop, so the walk cannot cycle."""
    r = REACH + 0.04  # a segment closer than this to the block centre (max-norm) touches it
    c = REACH + 0.12
    nodes = jnp.concatenate([goal[None], block + c * jnp.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])])
    ts = jnp.linspace(0.0, 1.0, 24)[:, None, None, None]

    def visible(p, q):  # p (..., 2), q (..., 2) -> (...)
        seg = p + ts * (q - p)
        return ~jnp.any(jnp.max(jnp.abs(seg - block), axis=-1) < r, axis=0)

    pair = visible(nodes[:, None], nodes[None, :])
    w = jnp.where(pair, jnp.linalg.norm(nodes[:, None] - nodes[None, :], axis=-1), jnp.inf)
    to_go = jnp.full((5,), jnp.inf).at[0].set(0.0)
    for _ in range(5):
        to_go = jnp.minimum(to_go, jnp.min(w + to_go[None, :], axis=1))
    hop = jnp.linalg.norm(nodes - agent, axis=-1)
    usable = visible(jnp.broadcast_to(agent, nodes.shape), nodes) & ((hop > 0.05) | (jnp.arange(5) == 0))
    best = jnp.argmin(jnp.where(usable, hop + to_go, jnp.inf))
    return nodes[best]
