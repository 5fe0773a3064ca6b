"""Fetch Pick & Place and Fetch Stack Two on the Fetch robot (goalGAIL paper, section 5;
REFERENCE.md).

The robot is gymnasium-robotics' Fetch model (its ``robot.xml``, ``shared.xml`` and meshes,
read from the installed ``gymnasium-robotics`` package); the scenes around it are
``envs/assets/fetch_*.xml``.  The task is driven as gymnasium-robotics' ``FetchPickAndPlace``
drives it: an action ``a`` in ``[-1, 1]^4`` moves the mocap body welded to the gripper to the
gripper's current position plus ``0.05 a[:3]`` (orientation: the gripper's plus
``(1, 0, 1, 0)``), sets both finger actuators to their finger's position plus ``a[3]``, and
runs 20 substeps of 2 ms.  The start state is theirs (the same set-up: the gripper moved
above the table and settled for 10 steps), the cubes are placed as there (uniform within
0.15 of the gripper, at least 0.1 from it), and goals are drawn as there.  Observations read
the gripper and cube sites as ``MjData`` holds them after a step (gymnasium-robotics reads
them there too).  One departure: the solver's warm start is off, so a step depends on
``(qpos, qvel, action)`` alone (``tests/test_fetch_gym_oracle.py`` measures the difference).

* ``fetch_pick_and_place``: observation (10) = gripper xyz, cube xyz, cube - gripper, one
  finger's position (the first 10 dims of gymnasium-robotics' observation, the authors'
  input); goal (3) = the cube's position, on the table or (half of them) up to 0.45 above
  it; success within 0.05; T = 100.
* ``fetch_stack_two``: observation (16) = gripper, cube 0, cube 1, both cubes relative to
  the gripper, one finger; goal (6) = both cubes' positions; success: 6-D distance below
  0.08; T = 150.  By default the authors' goal (``first_in_place``): cube 0's goal is where
  cube 0 stands at reset and cube 1's goal is 0.025 above it, i.e. one pick-and-place of
  cube 1 onto cube 0.  Options: ``stack_height=0.05`` (a real stack of 5 cm cubes) and
  ``stack_goal="random"`` (cube 0 first carried to a random spot on the table).

``arm_collisions``: the arm's mesh geoms collide as in gymnasium-robotics (the C MuJoCo
default); off, only the gripper (its mesh without the 1 mm contact margin), its fingers, the
table, the floor and the cubes do (MJX's default: MJX's documentation advises against many
mesh collisions, and MJX has no mesh collisions with a margin).
"""
from __future__ import annotations

import importlib.util
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from gcil_jax.envs.base import EnvState
from gcil_jax.envs.physics import Physics, default_backend

ASSETS = os.path.join(os.path.dirname(__file__), "assets")
N_SUBSTEPS = 20
HALF = 0.025  # cube half-size
OBJ_RANGE = TARGET_RANGE = 0.15
AIR_MAX = 0.45
STEP = 0.05  # at most 5 cm of mocap motion per axis per step
ROT = np.array([1.0, 0.0, 1.0, 0.0], np.float32)  # gymnasium-robotics' fixed rotation "delta"
N_EVAL = 100
EVAL_SEED = 4321
STACK_GOALS = ("in_place", "random")
# gymnasium-robotics' FetchPickAndPlace set-up: the base's slide joints, then the gripper is
# moved by the mocap to [-0.498, 0.005, -0.431 + 0.2] from its grip site and settled 10 steps
INITIAL_JOINTS = {"robot0:slide0": 0.405, "robot0:slide1": 0.48, "robot0:slide2": 0.0}
INITIAL_CUBE = [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0]
SETUP_OFFSET = np.array([-0.498, 0.005, -0.431 + 0.2])
# a box around the robot's reach, for the bounds demo files are checked against
REACH = np.array([1.2, 1.2, 1.2], np.float32)


def robot_assets() -> dict[str, bytes]:
    """gymnasium-robotics' Fetch robot files (``shared.xml``, ``robot.xml``, meshes, the cube's
    texture), by the names the scene files use; ``ValueError`` when it is not installed."""
    spec = importlib.util.find_spec("gymnasium_robotics")  # locates the package without importing it
    if spec is None or spec.origin is None:
        raise ValueError("the Fetch tasks need the Fetch robot model of gymnasium-robotics: "
                         "pip install gymnasium-robotics")
    root = os.path.join(os.path.dirname(spec.origin), "envs", "assets")
    files = {}
    for sub, names in (("fetch", ("shared.xml", "robot.xml")), ("stls/fetch", None), ("textures", ("block.png",))):
        d = os.path.join(root, sub)
        for n in names or sorted(os.listdir(d)):
            with open(os.path.join(d, n), "rb") as f:
                files[n] = f.read()
    return files


def load_scene(name: str, arm_collisions: bool = True) -> mujoco.MjModel:
    """The compiled scene ``envs/assets/NAME.xml`` around gymnasium-robotics' robot, with the
    mocap weld reset as gymnasium-robotics resets it before its set-up."""
    with open(os.path.join(ASSETS, f"{name}.xml")) as f:
        xml = f.read()
    files = robot_assets()
    include = {k: v for k, v in files.items() if k.endswith(".xml")}
    spec = mujoco.MjSpec.from_string(xml, include=include, assets={k: v for k, v in files.items() if k not in include})
    if not arm_collisions:
        for g in spec.geoms:
            if g.type == mujoco.mjtGeom.mjGEOM_MESH and g.name != "robot0:gripper_link":
                g.contype = g.conaffinity = 0
            elif g.type == mujoco.mjtGeom.mjGEOM_MESH:
                g.margin = 0.0  # MJX collides meshes without a margin only
    m = spec.compile()
    for i in range(m.neq):  # gymnasium-robotics' reset_mocap_welds
        if m.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            m.eq_data[i, :7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    return m


class _Fetch:
    VERSION_NOTE = " (version 2: gymnasium-robotics' Fetch robot; version 1 was a reduced end effector)"
    n_obj: int
    horizon: int
    gamma = 0.98
    act_dim = 4
    success_dist: float

    def __init__(self, physics: str | None = None, arm_collisions: bool | None = None):
        backend = physics or default_backend()
        self.arm_collisions = (backend == "mujoco") if arm_collisions is None else bool(arm_collisions)
        m = load_scene(self.name, self.arm_collisions)
        self.physics = Physics(m, n_substeps=N_SUBSTEPS, backend=backend)
        jq = lambda n: int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])  # noqa: E731
        self._cube_adr = [jq(f"object{i}:joint") for i in range(self.n_obj)]
        # the actuators' fingers (ctrl = finger position + a[3]) and the observed finger: the
        # first of gymnasium-robotics' two gripper_state entries
        self._act_adr = np.array([int(m.jnt_qposadr[m.actuator_trnid[i, 0]]) for i in range(m.nu)])
        self._finger_adr = jq("robot0:r_gripper_finger_joint")
        self._setup(m)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(physics={self.physics.backend!r}, arm_collisions={self.arm_collisions})"

    def _setup(self, m: mujoco.MjModel) -> None:
        """gymnasium-robotics' ``_env_setup``, once, in C MuJoCo: the start state, the initial
        grip position the goals are drawn around, the cubes' resting height and the sensors
        at the start state (constant but for the cubes)."""
        d = mujoco.MjData(m)
        for n, v in INITIAL_JOINTS.items():
            d.joint(n).qpos = v
        for i in range(self.n_obj):
            d.joint(f"object{i}:joint").qpos = INITIAL_CUBE
        mujoco.mj_forward(m, d)
        d.mocap_pos[0] = SETUP_OFFSET + d.site("robot0:grip").xpos
        d.mocap_quat[0] = [1.0, 0.0, 1.0, 0.0]
        for _ in range(10):
            mujoco.mj_step(m, d, nstep=N_SUBSTEPS)
        self.grip0 = d.site("robot0:grip").xpos.astype(np.float32).copy()
        self.height = np.float32(d.site("object0").xpos[2])
        self._qpos0 = d.qpos.astype(np.float32).copy()
        self._qvel0 = d.qvel.astype(np.float32).copy()
        mujoco.mj_forward(m, d)  # the sensors at the start state (gymnasium-robotics' reset ends with mj_forward)
        self._sens0 = d.sensordata.astype(np.float32).copy()

    # -- state <-> observation --------------------------------------------------------
    def _obs(self, qpos, sens):
        grip = sens[0:3]
        cubes = [sens[10 + 3 * i: 13 + 3 * i] for i in range(self.n_obj)]
        return jnp.concatenate([grip, *cubes, *[c - grip for c in cubes], qpos[self._finger_adr][None]])

    def _cubes_of(self, obs):
        return [obs[..., 3 + 3 * i: 6 + 3 * i] for i in range(self.n_obj)]

    def _initial_xy(self, key, n):
        """``n`` cube positions, each uniform within 0.15 of the grip and at least 0.1 from it."""
        cand = jnp.asarray(self.grip0[:2]) + jax.random.uniform(key, (32, n, 2), minval=-OBJ_RANGE, maxval=OBJ_RANGE)
        ok = jnp.linalg.norm(cand - self.grip0[:2], axis=-1) >= 0.1
        return cand[jnp.argmax(ok, axis=0), jnp.arange(n)]  # each cube its first fit

    def _cube_xy(self, key, goal):
        return self._initial_xy(key, self.n_obj)

    def state_from_qpos(self, qpos, qvel, goal) -> EnvState:
        """The episode start at ``(qpos, qvel)`` with the robot at its start pose (sensors at
        the start pose, the cubes where ``qpos`` puts them)."""
        sens = jnp.asarray(self._sens0)
        for i, a in enumerate(self._cube_adr):
            sens = sens.at[10 + 3 * i: 13 + 3 * i].set(qpos[a: a + 3])
        obs = self._obs(qpos, sens)
        return EnvState(obs=obs, goal=goal, t=jnp.zeros((), jnp.int32),
                        success=self.is_success(self.achieved_goal(obs), goal), physics=(qpos, qvel, sens))

    # -- protocol ---------------------------------------------------------------------
    def reset_to(self, key: jax.Array, goal: jax.Array) -> EnvState:
        xy = self._cube_xy(jax.random.fold_in(key, 1), goal)
        qpos = jnp.asarray(self._qpos0)
        for i, a in enumerate(self._cube_adr):
            qpos = qpos.at[a: a + 2].set(xy[i])
        return self.state_from_qpos(qpos, jnp.asarray(self._qvel0), goal)

    def reset(self, key: jax.Array) -> EnvState:
        kg, ks = jax.random.split(key)
        return self.reset_to(ks, self.sample_goal(kg))

    def controls(self, qpos, sens, action):
        """gymnasium-robotics' ``_set_action``: the finger actuators' targets and the mocap's."""
        a = jnp.clip(action, -1.0, 1.0)
        ctrl = qpos[self._act_adr] + a[3]
        mocap = jnp.concatenate([sens[3:6] + STEP * a[:3], sens[6:10] + jnp.asarray(ROT)])
        return ctrl, mocap

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        qpos, qvel, sens = state.physics
        ctrl, mocap = self.controls(qpos, sens, action)
        qpos, qvel, sens = self.physics.step_sensed(qpos, qvel, ctrl, mocap)
        obs = self._obs(qpos, sens)
        return state.replace(obs=obs, t=state.t + 1, physics=(qpos, qvel, sens),
                             success=state.success | self.is_success(self.achieved_goal(obs), state.goal))

    def achieved_goal(self, obs: jax.Array) -> jax.Array:
        return obs[..., 3: 3 + 3 * self.n_obj]

    def is_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        return jnp.linalg.norm(achieved - goal, axis=-1) < self.success_dist

    def eval_goals(self) -> jax.Array:
        keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), N_EVAL)
        return jax.jit(jax.vmap(self.sample_goal))(keys)

    def bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The gripper within a box around the arm's reach; finger position within its joint
        range; cubes below the top of that box and otherwise unbounded: the scene's floor is
        a plane, but a cube pushed off the table may fall past its edge and drift."""
        grip = (self.grip0 - REACH, self.grip0 + REACH)
        cube = (np.full(3, -np.inf), np.r_[np.full(2, np.inf), self.grip0[2] + REACH[2]])
        rel = (cube[0] - grip[1], cube[1] - grip[0])
        n = self.n_obj
        lo = np.concatenate([grip[0], *[cube[0]] * n, *[rel[0]] * n, [-0.01]]).astype(np.float32)
        hi = np.concatenate([grip[1], *[cube[1]] * n, *[rel[1]] * n, [0.06]]).astype(np.float32)
        goal = (np.tile(cube[0], n).astype(np.float32), np.tile(cube[1], n).astype(np.float32))
        return {"obs": (lo, hi), "goal": goal}

    # -- the scripted expert ----------------------------------------------------------
    def expert_action(self, obs: jax.Array, goal: jax.Array) -> jax.Array:
        grip, finger = obs[:3], obs[-1]
        cubes = self._cubes_of(obs)
        goals = [goal[3 * i: 3 * i + 3] for i in range(self.n_obj)]
        if self.n_obj == 1:
            return _pick_place(grip, finger, cubes[0], goals[0], self.height)
        placed0 = jnp.linalg.norm(cubes[0] - goals[0]) < 0.02
        holding0 = (jnp.linalg.norm(cubes[0] - grip) < 0.02) & (finger < 0.03)
        release = jnp.concatenate([jnp.zeros(3), jnp.ones(1)])  # open in place
        second = jnp.where(holding0, release, _pick_place(grip, finger, cubes[1], goals[1], self.height))
        return jnp.where(placed0, second, _pick_place(grip, finger, cubes[0], goals[0], self.height))


def _toward(grip, target, gripper):
    delta = (target - grip) / STEP
    delta = delta / jnp.maximum(1.0, jnp.max(jnp.abs(delta)))
    return jnp.concatenate([delta, jnp.array([gripper])])


def _pick_place(grip, finger, cube, goal, height):
    """Approach above the cube, descend with open fingers, close, carry (high, then down)
    to the goal.  Stateless: every phase is read off the observation."""
    rel = cube - grip
    xy_err = jnp.linalg.norm(rel[:2])
    held = (jnp.linalg.norm(rel) < 0.02) & (finger < 0.03)
    at_grasp = jnp.linalg.norm(rel) < 0.012
    carry_z = jnp.maximum(goal[2], height + 0.08)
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
    version = 2
    n_obj = 1
    obs_dim = 10
    goal_dim = 3
    horizon = 100
    success_dist = 0.05
    # The authors' evaluation (and sampling) stopped at gym's 50-step TimeLimit for
    # FetchPickAndPlace-v1: runs also log `coverage_50`, success within the first 50 steps.
    authors_eval_steps = 50
    stored_success = "time_limit"  # what the authors' GAIL read back as success (REFERENCE.md)

    def sample_goal(self, key: jax.Array) -> jax.Array:
        k1, k2, k3 = jax.random.split(key, 3)
        g = jnp.asarray(self.grip0) + jax.random.uniform(k1, (3,), minval=-TARGET_RANGE, maxval=TARGET_RANGE)
        air = jax.random.uniform(k2) < 0.5
        z = self.height + jnp.where(air, jax.random.uniform(k3, minval=0.0, maxval=AIR_MAX), 0.0)
        return g.at[2].set(z)


class FetchStackTwo(_Fetch):
    name = "fetch_stack_two"
    version = 2
    n_obj = 2
    obs_dim = 16
    goal_dim = 6
    horizon = 150
    success_dist = 0.08
    stored_success = "none"

    def __init__(self, physics: str | None = None, arm_collisions: bool | None = None,
                 stack_goal: str = "in_place", stack_height: float = 0.025):
        if stack_goal not in STACK_GOALS:
            raise ValueError(f"unknown stack_goal {stack_goal!r}; choose from {', '.join(STACK_GOALS)}")
        self.stack_goal, self.stack_height = stack_goal, float(stack_height)
        super().__init__(physics, arm_collisions)

    def __repr__(self) -> str:
        return (f"FetchStackTwo(physics={self.physics.backend!r}, arm_collisions={self.arm_collisions}, "
                f"stack_goal={self.stack_goal!r}, stack_height={self.stack_height})")

    def sample_goal(self, key: jax.Array) -> jax.Array:
        """``in_place``: cube 0's goal is a start position of cube 0 (the episode starts with
        cube 0 there, see :meth:`reset_to`); ``random``: a point on the table within 0.15 of
        the grip.  Cube 1's goal: ``stack_height`` above cube 0's."""
        if self.stack_goal == "in_place":
            xy = self._initial_xy(key, 1)[0]
        else:
            xy = jnp.asarray(self.grip0[:2]) + jax.random.uniform(key, (2,), minval=-TARGET_RANGE, maxval=TARGET_RANGE)
        g0 = jnp.concatenate([xy, jnp.asarray(self.height)[None]])
        return jnp.concatenate([g0, g0 + jnp.array([0.0, 0.0, self.stack_height])])

    def _cube_xy(self, key, goal):
        """Both cubes placed as in the authors' two-cube scene (each within 0.15 of the grip and
        at least 0.1 from it, independently); with ``in_place`` goals cube 0 stands at its goal."""
        xy = self._initial_xy(key, 2)
        return xy.at[0].set(goal[:2]) if self.stack_goal == "in_place" else xy
