"""Fetch Pick & Place and Fetch Stack Two (goalGAIL paper, section 5; REFERENCE.md).

The geometry, goal distributions, thresholds and 4-D action of the standard Fetch tasks
(gymnasium-robotics ``FetchPickAndPlace``): table top at z = 0.4, 5 cm cubes starting
within 0.15 of the gripper (and at least 0.1 from it), goals within 0.15 of the initial
gripper position, on the table or (half of the pick-and-place goals) up to 0.45 above it.
The action moves the end effector by at most 5 cm per axis per step and sets the finger
opening.  Physics: ``envs/assets/fetch_*.xml`` on either backend of
:class:`envs.physics.Physics` (the arm is reduced to its end effector, see the XML).

* ``fetch_pick_and_place``: observation (10) = gripper xyz, cube xyz, cube - gripper,
  finger opening (the original's first 10 dims); goal (3) = cube position; success
  within 0.05; T = 100.
* ``fetch_stack_two``: observation (16) = gripper, cube 0, cube 1, both relative
  positions, finger; goal (6) = both cube positions, cube 1 on top of cube 0; success: 6-D
  distance below 0.08; T = 150.
"""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax.envs.base import EnvState
from gcil_jax.envs.physics import Physics

ASSETS = os.path.join(os.path.dirname(__file__), "assets")
GRIP0 = np.array([1.3419, 0.7491, 0.5347], np.float32)  # gripper start (world)
HEIGHT = 0.425  # cube centre resting on the table
HALF = 0.025  # cube half-size
OBJ_RANGE = TARGET_RANGE = 0.15
AIR_MAX = 0.45
STEP = 0.05
N_EVAL = 100
EVAL_SEED = 4321
# the gripper's servo targets are kept in a box around the table (offsets from GRIP0)
LO = np.array([-0.35, -0.45, -0.14], np.float32)
HI = np.array([0.35, 0.45, 0.5], np.float32)


class _Fetch:
    n_obj: int
    horizon: int
    gamma = 0.98
    act_dim = 4

    def __init__(self, physics: str | None = None, n_substeps: int = 20):
        with open(os.path.join(ASSETS, f"{self.name}.xml")) as f:
            self.physics = Physics(f.read(), n_substeps=n_substeps, backend=physics)
        self._qpos0 = np.asarray(self.physics.model.qpos0, np.float32)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(physics={self.physics.backend!r})"

    # -- state <-> observation --------------------------------------------------------
    def _parts(self, qpos):
        grip = jnp.asarray(GRIP0) + qpos[:3]
        cubes = [qpos[5 + 7 * i: 8 + 7 * i] for i in range(self.n_obj)]
        return grip, cubes, qpos[3]

    def _obs(self, qpos):
        grip, cubes, finger = self._parts(qpos)
        return jnp.concatenate([grip, *cubes, *[c - grip for c in cubes], finger[None]])

    def _cubes_of(self, obs):
        return [obs[..., 3 + 3 * i: 6 + 3 * i] for i in range(self.n_obj)]

    def _initial_cubes(self, key):
        cand = jnp.asarray(GRIP0[:2]) + jax.random.uniform(key, (32, self.n_obj, 2), minval=-OBJ_RANGE, maxval=OBJ_RANGE)
        ok = jnp.all(jnp.linalg.norm(cand - GRIP0[:2], axis=-1) >= 0.1, axis=-1)
        if self.n_obj == 2:
            ok &= jnp.linalg.norm(cand[:, 0] - cand[:, 1], axis=-1) >= 0.08
        return cand[jnp.argmax(ok)]  # (n_obj, 2)

    # -- protocol ---------------------------------------------------------------------
    def reset_to(self, key: jax.Array, goal: jax.Array) -> EnvState:
        xy = self._initial_cubes(jax.random.fold_in(key, 1))
        qpos = jnp.asarray(self._qpos0).at[3:5].set(0.05)  # fingers open
        for i in range(self.n_obj):
            qpos = qpos.at[5 + 7 * i: 8 + 7 * i].set(jnp.array([xy[i, 0], xy[i, 1], HEIGHT]))
            qpos = qpos.at[8 + 7 * i: 12 + 7 * i].set(jnp.array([1.0, 0.0, 0.0, 0.0]))
        qvel = jnp.zeros(self.physics.nv, jnp.float32)
        obs = self._obs(qpos)
        return EnvState(obs=obs, goal=goal, t=jnp.zeros((), jnp.int32),
                        success=self.is_success(self.achieved_goal(obs), goal), physics=(qpos, qvel))

    def reset(self, key: jax.Array) -> EnvState:
        kg, ks = jax.random.split(key)
        return self.reset_to(ks, self.sample_goal(kg))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        qpos, qvel = state.physics
        a = jnp.clip(action, -1.0, 1.0)
        target = jnp.clip(qpos[:3] + STEP * a[:3], LO, HI)
        finger = 0.025 * (a[3] + 1.0)  # -1 closed .. +1 open (5 cm per finger)
        ctrl = jnp.concatenate([target, jnp.stack([finger, finger])])
        qpos, qvel = self.physics.step(qpos, qvel, ctrl)
        obs = self._obs(qpos)
        return state.replace(obs=obs, t=state.t + 1, physics=(qpos, qvel),
                             success=state.success | self.is_success(self.achieved_goal(obs), state.goal))

    def achieved_goal(self, obs: jax.Array) -> jax.Array:
        return obs[..., 3: 3 + 3 * self.n_obj]

    def is_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        return jnp.linalg.norm(achieved - goal, axis=-1) < self.success_dist

    def eval_goals(self) -> jax.Array:
        keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), N_EVAL)
        return jax.jit(jax.vmap(self.sample_goal))(keys)

    # -- the scripted expert ----------------------------------------------------------
    def bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The gripper within its servo box; finger opening within its joint range; cubes below
        the top of the gripper's reach (+0.1) and otherwise unbounded: the scene has no floor,
        so a cube pushed or dropped off the table falls and drifts without limit."""
        grip = (GRIP0 + LO, GRIP0 + HI)
        cube = (np.full(3, -np.inf), np.r_[np.full(2, np.inf), GRIP0[2] + HI[2] + 0.1])
        rel = (cube[0] - grip[1], cube[1] - grip[0])
        n = self.n_obj
        lo = np.concatenate([grip[0], *[cube[0]] * n, *[rel[0]] * n, [-0.01]]).astype(np.float32)
        hi = np.concatenate([grip[1], *[cube[1]] * n, *[rel[1]] * n, [0.06]]).astype(np.float32)
        goal = (np.tile(cube[0], n).astype(np.float32), np.tile(cube[1], n).astype(np.float32))
        return {"obs": (lo, hi), "goal": goal}

    def expert_action(self, obs: jax.Array, goal: jax.Array) -> jax.Array:
        grip, finger = obs[:3], obs[-1]
        cubes = self._cubes_of(obs)
        goals = [goal[3 * i: 3 * i + 3] for i in range(self.n_obj)]
        if self.n_obj == 1:
            return _pick_place(grip, finger, cubes[0], goals[0])
        placed0 = jnp.linalg.norm(cubes[0] - goals[0]) < 0.02
        holding0 = (jnp.linalg.norm(cubes[0] - grip) < 0.02) & (finger < 0.03)
        release = jnp.concatenate([jnp.zeros(3), jnp.ones(1)])  # open in place
        second = jnp.where(holding0, release, _pick_place(grip, finger, cubes[1], goals[1]))
        return jnp.where(placed0, second, _pick_place(grip, finger, cubes[0], goals[0]))


def _toward(grip, target, gripper):
    delta = (target - grip) / STEP
    delta = delta / jnp.maximum(1.0, jnp.max(jnp.abs(delta)))
    return jnp.concatenate([delta, jnp.array([gripper])])


def _pick_place(grip, finger, cube, goal):
    """Approach above the cube, descend with open fingers, close, carry (high, then down)
    to the goal.  Stateless: every phase is read off the observation."""
    rel = cube - grip
    xy_err = jnp.linalg.norm(rel[:2])
    held = (jnp.linalg.norm(rel) < 0.02) & (finger < 0.03)
    at_grasp = jnp.linalg.norm(rel) < 0.012
    carry_z = jnp.maximum(goal[2], HEIGHT + 0.08)
    over_goal = jnp.linalg.norm(goal[:2] - grip[:2]) < 0.01
    carry = jnp.where(over_goal, goal, jnp.concatenate([goal[:2], carry_z[None]]))
    carry = jnp.where((grip[2] < carry_z - 0.01) & ~over_goal, jnp.concatenate([grip[:2], carry_z[None]]), carry)
    a_carry = jnp.where(finger > 0.027, _toward(grip, grip, -1.0), _toward(grip, carry, -1.0))  # wait for the grip
    a_close = _toward(grip, cube, -1.0)
    a_descend = jnp.where(finger > 0.04, _toward(grip, cube, 1.0), _toward(grip, grip + jnp.array([0, 0, 0.01]), 1.0))
    above = cube + jnp.array([0.0, 0.0, 0.08])
    low = grip[2] < cube[2] + 0.06
    a_above = jnp.where(low & (xy_err > 0.02), _toward(grip, jnp.concatenate([grip[:2], above[2:]]), 1.0),
                        _toward(grip, above, 1.0))
    return jnp.where(held, a_carry, jnp.where(at_grasp, a_close, jnp.where(xy_err < 0.01, a_descend, a_above)))


class FetchPickAndPlace(_Fetch):
    name = "fetch_pick_and_place"
    version = 1
    n_obj = 1
    obs_dim = 10
    goal_dim = 3
    horizon = 100
    success_dist = 0.05
    # The authors' evaluation (and sampling) stopped at gym's 50-step TimeLimit for
    # FetchPickAndPlace-v1: runs also log `coverage_50`, success within the first 50 steps.
    authors_eval_steps = 50

    def sample_goal(self, key: jax.Array) -> jax.Array:
        k1, k2, k3 = jax.random.split(key, 3)
        g = jnp.asarray(GRIP0) + jax.random.uniform(k1, (3,), minval=-TARGET_RANGE, maxval=TARGET_RANGE)
        air = jax.random.uniform(k2) < 0.5
        z = HEIGHT + jnp.where(air, jax.random.uniform(k3, minval=0.0, maxval=AIR_MAX), 0.0)
        return g.at[2].set(z)


class FetchStackTwo(_Fetch):
    name = "fetch_stack_two"
    version = 1
    n_obj = 2
    obs_dim = 16
    goal_dim = 6
    horizon = 150
    success_dist = 0.08

    def sample_goal(self, key: jax.Array) -> jax.Array:
        g0 = jnp.asarray(GRIP0[:2]) + jax.random.uniform(key, (2,), minval=-TARGET_RANGE, maxval=TARGET_RANGE)
        return jnp.array([g0[0], g0[1], HEIGHT, g0[0], g0[1], HEIGHT + 2 * HALF])
