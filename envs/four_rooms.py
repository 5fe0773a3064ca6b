"""Continuous Four Rooms (goalGAIL paper, section 5; geometry from REFERENCE.md).

Original coordinates are kept: a 25 x 25 grid of unit cells centred on integers
``x, y in [-20, 4]``; cell index ``i = x + 20``.  The outer ring is wall, the inner walls are
the cells centred on ``x = -8`` and ``y = -8``, and each inner wall half has a one-cell door
at its middle: ``(-14, -8), (-2, -8), (-8, -14), (-8, -2)``.  Free space is
``[-19.5, 3.5]^2`` minus the inner walls: 4 rooms of 11 x 11 cells plus 4 doors = 488
cells.  The agent is a point of radius 0.1 that starts at ``(0, 0)`` (top-right room); an
action ``a in [-1, 1]^2`` moves it by ``0.2 * a``; a move into a wall cell slides along the
wall (``walls="slide"``, the default) or is not taken (``walls="refuse"``, the authors').
Success is a distance to the goal below 1.0.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax.envs.base import EnvState

GRID = 25
OFFSET = 20  # cell index = coordinate + OFFSET
WALL_C = -8  # inner walls are the cells centred on x = -8 and y = -8
DOORS = np.array([(-8.0, -2.0), (-14.0, -8.0), (-8.0, -14.0), (-2.0, -8.0)], np.float32)
START = np.array([0.0, 0.0], np.float32)
STEP = 0.2
RADIUS = 0.1
SUCCESS_DIST = 1.0
HORIZON = 300


def _wall_grid() -> np.ndarray:
    wall = np.zeros((GRID, GRID), bool)  # wall[i, j]: cell centred at (i - 20, j - 20)
    wall[0, :] = wall[-1, :] = wall[:, 0] = wall[:, -1] = True
    c = WALL_C + OFFSET
    wall[c, :] = True
    wall[:, c] = True
    for x, y in DOORS:
        wall[int(x) + OFFSET, int(y) + OFFSET] = False
    return wall


WALLS = _wall_grid()
FREE_CELLS = np.argwhere(~WALLS).astype(np.int32)  # (488, 2) cell indices, row-major order
FREE_CENTRES = (FREE_CELLS - OFFSET).astype(np.float32)

# ---------------------------------------------------------------------------------------
# Regions for the scripted expert.  The four rooms and four doors form a cycle of eight
# regions; even ids are rooms, odd ids doors:
#   0 top-right room, 1 door (-8,-2), 2 top-left, 3 door (-14,-8), 4 bottom-left,
#   5 door (-8,-14), 6 bottom-right, 7 door (-2,-8).
# ---------------------------------------------------------------------------------------
ROOM_BOXES = np.array(
    [
        [[-7.5, -7.5], [3.5, 3.5]],  # 0 top-right
        [[-19.5, -7.5], [-8.5, 3.5]],  # 2 top-left
        [[-19.5, -19.5], [-8.5, -8.5]],  # 4 bottom-left
        [[-7.5, -19.5], [3.5, -8.5]],  # 6 bottom-right
    ],
    np.float32,
)
N_REGIONS = 8
DOOR_OF_REGION = {1: 0, 3: 1, 5: 2, 7: 3}  # region id -> index into DOORS
MAX_DOORS_ON_PATH = 4


def _region_tables():
    boxes = np.zeros((N_REGIONS, 2, 2), np.float32)
    centre = np.zeros((N_REGIONS, 2), np.float32)
    lat_axis = np.zeros((N_REGIONS,), np.int32)
    for r in range(N_REGIONS):
        if r % 2 == 0:
            boxes[r] = ROOM_BOXES[r // 2]
            centre[r] = boxes[r].mean(0)
        else:
            d = DOORS[DOOR_OF_REGION[r]]
            boxes[r] = [d - 0.5, d + 0.5]
            centre[r] = d
            lat_axis[r] = 1 if d[0] == WALL_C else 0  # door in the vertical wall: lateral = y
    # side[door, room]: centre of the room's cell adjacent to the door
    side = np.zeros((N_REGIONS, N_REGIONS, 2), np.float32)
    for r in range(1, N_REGIONS, 2):
        for room in ((r - 1) % N_REGIONS, (r + 1) % N_REGIONS):
            d = centre[r]
            normal = np.zeros(2, np.float32)
            ax = 1 - lat_axis[r]  # axis across the wall
            normal[ax] = np.sign(centre[room][ax] - d[ax])
            side[r, room] = d + normal
    # door points strictly between region a and region g going around the cycle in
    # direction +1 (index 0) or -1 (index 1); padded with repeats of the last point.
    path = np.zeros((N_REGIONS, N_REGIONS, 2, MAX_DOORS_ON_PATH, 2), np.float32)
    npath = np.zeros((N_REGIONS, N_REGIONS, 2), np.int32)
    for a in range(N_REGIONS):
        for g in range(N_REGIONS):
            for k, d in enumerate((1, -1)):
                nodes, n = [], (a + d) % N_REGIONS
                while n != g and a != g:
                    if n % 2 == 1:
                        nodes.append(centre[n])
                    n = (n + d) % N_REGIONS
                npath[a, g, k] = len(nodes)
                for m in range(MAX_DOORS_ON_PATH):
                    if nodes:
                        path[a, g, k, m] = nodes[min(m, len(nodes) - 1)]
    return boxes, centre, lat_axis, side, path, npath


BOXES, CENTRE, LAT_AXIS, SIDE, PATH, NPATH = _region_tables()
REGION_OF_CELL = np.full((GRID, GRID), -1, np.int32)
for _i, _j in FREE_CELLS:
    _x, _y = _i - OFFSET, _j - OFFSET
    _door = [k for k, d in enumerate(DOORS) if (d == (_x, _y)).all()]
    if _door:
        REGION_OF_CELL[_i, _j] = 2 * _door[0] + 1
    else:
        REGION_OF_CELL[_i, _j] = {(True, True): 0, (False, True): 2, (False, False): 4, (True, False): 6}[
            (_x > WALL_C, _y > WALL_C)
        ]


# Names of the regions (REGION_OF_CELL's ids), for reports per room.
REGION_NAMES = ("top-right room (start)", "door (-8, -2)", "top-left room", "door (-14, -8)",
                "bottom-left room", "door (-8, -14)", "bottom-right room", "door (-2, -8)")


def region_of(p) -> np.ndarray:
    """Region ids (REGION_NAMES) of points ``[..., 2]`` in free cells."""
    c = np.asarray(cell_index(jnp.asarray(p)))
    return REGION_OF_CELL[c[..., 0], c[..., 1]]


def cell_index(p: jax.Array) -> jax.Array:
    """Integer cell indices ``[..., 2]`` of points ``[..., 2]`` (clipped to the grid)."""
    return jnp.clip(jnp.floor(p + OFFSET + 0.5).astype(jnp.int32), 0, GRID - 1)


def in_wall(p: jax.Array) -> jax.Array:
    """Whether a point lies in a wall cell (or outside the grid)."""
    c = cell_index(p)
    outside = jnp.any((p < -OFFSET - 0.5) | (p > GRID - OFFSET - 0.5), axis=-1)
    return jnp.asarray(WALLS)[c[..., 0], c[..., 1]] | outside


def blocked(p: jax.Array) -> jax.Array:
    """Whether an agent of radius RADIUS centred at ``p`` overlaps a wall cell."""
    corners = jnp.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], jnp.float32) * (RADIUS - 1e-4)
    return jnp.any(in_wall(p[..., None, :] + corners), axis=-1)


@dataclasses.dataclass(frozen=True)
class FourRooms:
    """Continuous Four Rooms; observation = goal space = (x, y)."""

    name: str = "four_rooms"
    obs_dim: int = 2
    goal_dim: int = 2
    act_dim: int = 2
    horizon: int = HORIZON
    success_dist: float = SUCCESS_DIST
    # "slide" (the trainer's default, --walls): a move into a wall keeps its free axis;
    # "refuse" (REFERENCE.md): it is not taken
    walls: str = "slide"
    VERSION_NOTE = " (four_rooms: version 1 = --walls refuse, 2 = slide)"

    def __post_init__(self):
        if self.walls not in ("refuse", "slide"):
            raise ValueError(f"walls must be 'refuse' or 'slide', got {self.walls!r}")

    @property
    def version(self) -> int:
        """Recorded in demo files, so demos of one wall model do not load into the other."""
        return 1 if self.walls == "refuse" else 2

    @property
    def gamma(self) -> float:
        return 1.0 - 1.0 / self.horizon

    # -- protocol ---------------------------------------------------------------------
    def sample_goal(self, key: jax.Array) -> jax.Array:
        kc, ko = jax.random.split(key)
        cell = jax.random.randint(kc, (), 0, FREE_CENTRES.shape[0])
        off = jax.random.uniform(ko, (2,), minval=-0.5, maxval=0.5)
        return jnp.asarray(FREE_CENTRES)[cell] + off

    def reset_to(self, key: jax.Array, goal: jax.Array) -> EnvState:
        del key
        obs = jnp.asarray(START)
        return EnvState(obs=obs, goal=goal, t=jnp.zeros((), jnp.int32),
                        success=self.is_success(obs, goal))

    def reset(self, key: jax.Array) -> EnvState:
        return self.reset_to(key, self.sample_goal(key))

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        d = STEP * jnp.clip(action, -1.0, 1.0)
        new = state.obs + d
        obs = jnp.where(blocked(new), state.obs, new)
        if self.walls == "slide":  # like a servo against a wall: the tangential part still moves
            dx = state.obs + d * jnp.array([1.0, 0.0])
            dy = state.obs + d * jnp.array([0.0, 1.0])
            obs = jnp.where(blocked(new), jnp.where(blocked(dx), jnp.where(blocked(dy), state.obs, dy), dx), new)
        return state.replace(obs=obs, t=state.t + 1,
                             success=state.success | self.is_success(obs, state.goal))

    def achieved_goal(self, obs: jax.Array) -> jax.Array:
        return obs

    def is_success(self, achieved: jax.Array, goal: jax.Array) -> jax.Array:
        return jnp.linalg.norm(achieved - goal, axis=-1) < self.success_dist

    def bounds(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The free space's bounding box ``[-19.5, 3.5]^2`` (inside the outer wall ring)."""
        box = (np.full(2, -OFFSET + 0.5, np.float32), np.full(2, GRID - OFFSET - 1.5, np.float32))
        return {"obs": box, "goal": box}

    def eval_goals(self) -> jax.Array:
        return jnp.asarray(FREE_CENTRES)

    def expert_action(self, obs: jax.Array, goal: jax.Array) -> jax.Array:
        """Door-waypoint planner: go to the next door on the shorter way round the room
        cycle (entering it straight across the wall), then to the goal.  The action is
        the remaining offset over the step size, scaled down to ``[-1, 1]^2``."""
        ci, cg = cell_index(obs), cell_index(goal)
        reg = jnp.asarray(REGION_OF_CELL)
        a = reg[ci[0], ci[1]]
        g = reg[cg[0], cg[1]]
        # shorter way round the cycle, measured through the door centres
        pts = jnp.asarray(PATH)[a, g]  # (2, M, 2)
        n = jnp.asarray(NPATH)[a, g]  # (2,)
        hops = jnp.linalg.norm(pts[:, 1:] - pts[:, :-1], axis=-1).sum(-1)
        last = pts[jnp.arange(2), jnp.maximum(n - 1, 0)]
        cost = jnp.where(n > 0, jnp.linalg.norm(obs - pts[:, 0], axis=-1) + hops
                         + jnp.linalg.norm(last - goal, axis=-1),
                         jnp.linalg.norm(obs - goal, axis=-1))
        d = jnp.where(cost[1] < cost[0], -1, 1)
        nxt = (a + d) % N_REGIONS
        other = (nxt + d) % N_REGIONS  # region beyond the next door
        box = jnp.asarray(BOXES)[a]
        same = jnp.clip(goal, box[0] + 0.15, box[1] - 0.15)
        side = jnp.asarray(SIDE)
        # in a room heading for a door: line up with it, then cross straight through
        lat = jnp.asarray(LAT_AXIS)[nxt]
        door = jnp.asarray(CENTRE)[nxt]
        aligned = jnp.abs(obs[lat] - door[lat]) < 0.25
        via_door = jnp.where(aligned, side[nxt, other], side[nxt, a])
        # in a door heading for a room: go to that room's cell next to the door
        from_door = side[a, nxt]
        target = jnp.where(a == g, same, jnp.where(a % 2 == 0, via_door, from_door))
        delta = (target - obs) / STEP
        return delta / jnp.maximum(1.0, jnp.max(jnp.abs(delta)))
