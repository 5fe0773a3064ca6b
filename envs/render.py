"""Pictures of a task's state, as ``uint8 [height, width, 3]`` frames.

* MuJoCo tasks (Block Pusher, the Fetch tasks): offscreen MuJoCo rendering of the scene's
  ``gcil_view`` camera, with the goal drawn as markers that take no part in the physics
  (Block Pusher also gets a drawn floor).  Headless: ``import gcil_jax`` sets ``MUJOCO_GL``
  to ``egl`` where no display is set and none is chosen (``osmesa`` also works where installed).
* Four Rooms: a top view drawn with NumPy (walls, the success disc around the goal, the
  agent and its path so far).

    r = FrameRenderer(task, width=320, height=320)
    frame = r(state, path=[...])   # path: earlier observations, drawn for Four Rooms
"""
from __future__ import annotations

import os

import numpy as np

CAMERA = "gcil_view"
GOAL_RGBA = ((0.1, 0.75, 0.2, 0.6), (0.2, 0.4, 0.95, 0.6))  # first and second goal position


class FrameRenderer:
    """Frames of ``task``'s states (one environment's state, not a batch)."""

    def __init__(self, task, width: int = 320, height: int = 320):
        if width < 16 or height < 16 or width > 4096 or height > 4096:
            raise ValueError(f"frame size {width}x{height}: give 16 to 4096 pixels per side")
        self.task, self.width, self.height = task, int(width), int(height)
        self._mj = None
        if hasattr(task, "physics") and hasattr(task.physics, "model"):
            self._init_mujoco()

    # ------------------------------------------------------------------ MuJoCo tasks
    def _init_mujoco(self):
        import mujoco

        m = self.task.physics.model
        if m.vis.global_.offwidth < self.width or m.vis.global_.offheight < self.height:
            m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.width)
            m.vis.global_.offheight = max(m.vis.global_.offheight, self.height)
        try:
            renderer = mujoco.Renderer(m, self.height, self.width)
        except Exception as e:  # noqa: BLE001  (no GL: EGL / OSMesa missing)
            raise RuntimeError(f"cannot render offscreen with MUJOCO_GL={os.environ.get('MUJOCO_GL', 'glfw')!r} "
                               f"({type(e).__name__}: {' '.join(str(e).split())[:200]}); install EGL (libegl1) or "
                               "OSMesa and set MUJOCO_GL=egl or osmesa") from None
        cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
        self._mj = (mujoco, renderer, mujoco.MjData(m), cam if cam >= 0 else -1)

    def _marker(self, scene, kind, size, pos, rgba):
        mujoco = self._mj[0]
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        scene.ngeom += 1

    def _mujoco_frame(self, state) -> np.ndarray:
        mujoco, renderer, data, cam = self._mj
        qpos, qvel = (np.asarray(x, np.float64) for x in state.physics[:2])
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.task.physics.model, data)
        renderer.update_scene(data, camera=cam)
        scene = renderer.scene
        goal = np.asarray(state.goal, np.float64)
        sphere, box = mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_BOX
        if self.task.goal_dim == 4:  # Block Pusher: block goal (x, y), agent goal (x, y), on a drawn floor
            self._marker(scene, box, (3.0, 3.0, 0.01), (0.0, 0.0, -0.32), (0.33, 0.36, 0.42, 1.0))
            r = float(self.task.success_dist)
            self._marker(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, (r, 0.005, 0), (goal[0], goal[1], -0.30), GOAL_RGBA[0])
            self._marker(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, (0.1, 0.005, 0), (goal[2], goal[3], -0.30), GOAL_RGBA[1])
        else:  # Fetch: a sphere at each cube's goal
            for i in range(self.task.goal_dim // 3):
                self._marker(scene, sphere, (0.02, 0, 0), goal[3 * i: 3 * i + 3], GOAL_RGBA[i % 2])
        return renderer.render().copy()

    # ------------------------------------------------------------------ Four Rooms
    def _init_four_rooms(self):
        """The map's pixels, once: walls drawn, each pixel's world coordinates kept."""
        from gcil_jax.envs import four_rooms as fr

        H, W = self.height, self.width
        self._lo, self._span = -fr.OFFSET - 0.5, float(fr.GRID)  # the map [-20.5, 4.5]^2
        ys, xs = np.mgrid[0:H, 0:W]
        self._wx = self._lo + (xs + 0.5) / W * self._span
        self._wy = self._lo + (1.0 - (ys + 0.5) / H) * self._span
        cells = np.clip(np.floor(np.stack([self._wx, self._wy], -1) + 0.5).astype(int) + fr.OFFSET, 0, fr.GRID - 1)
        self._map = np.full((H, W, 3), 245, np.uint8)
        self._map[fr.WALLS[cells[..., 0], cells[..., 1]]] = (60, 60, 70)
        cell = W / self._span
        self._dot = _disc(max(1.0, 0.12 * cell))  # a path point
        self._agent = _disc(max(2.0, 0.35 * cell))
        self._fr = fr

    def _stamp(self, img, points, disc, colour):
        """Draw ``disc`` (pixel offsets) at each world point of ``points`` [n, 2]."""
        p = np.asarray(points, np.float64).reshape(-1, 2)
        col = ((p[:, 0] - self._lo) / self._span * self.width).astype(int)
        row = ((1.0 - (p[:, 1] - self._lo) / self._span) * self.height).astype(int)
        r = (row[:, None] + disc[0][None]).ravel()
        c = (col[:, None] + disc[1][None]).ravel()
        ok = (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)
        img[r[ok], c[ok]] = colour

    def _four_rooms_frame(self, state, path) -> np.ndarray:
        if not hasattr(self, "_map"):
            self._init_four_rooms()
        img = self._map.copy()
        goal = np.asarray(state.goal)
        near = (self._wx - goal[0]) ** 2 + (self._wy - goal[1]) ** 2 < self._fr.SUCCESS_DIST ** 2
        img[near] = (img[near] * 0.4 + np.array([40, 190, 70]) * 0.6).astype(np.uint8)
        if path:
            self._stamp(img, np.asarray(path)[:, :2], self._dot, (230, 140, 60))
        self._stamp(img, np.asarray(state.obs)[:2], self._agent, (210, 40, 40))
        return img

    def __call__(self, state, path=None) -> np.ndarray:
        if self._mj is not None:
            return self._mujoco_frame(state)
        return self._four_rooms_frame(state, path)

    def close(self) -> None:
        if self._mj is not None:
            self._mj[1].close()
            self._mj = None


def _disc(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Row and column offsets of the pixels within ``radius`` of a centre pixel."""
    r = int(np.ceil(radius))
    dy, dx = np.mgrid[-r: r + 1, -r: r + 1]
    inside = dy ** 2 + dx ** 2 < radius ** 2
    return dy[inside], dx[inside]
