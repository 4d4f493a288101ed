"""`PyBulletSim`: the one object that owns a PyBullet client (panda-gym style).

Every env owns its own client (DIRECT mode unless ``render_mode="human"``); the global default
client is never used, and no other module calls PyBullet. Bodies are created by name and
addressed by their PyBullet unique id (`body`). Units: metres, radians, world frame z-up;
orientations are quaternions (x, y, z, w). Every body is driven kinematically (poses and joint
states are written, never simulated).

PyBullet prints its build banner ("pybullet build time: ...") from C when it is imported (on
stderr, where it breaks progress bars); the import here sends the process's file descriptors 1
and 2 to ``/dev/null`` meanwhile (`quiet_output`), so envs and their worker processes print
nothing of their own.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pybullet_data


@contextlib.contextmanager
def quiet_output() -> Iterator[None]:
    """Send file descriptors 1 and 2 (C and Python stdout and stderr) to ``/dev/null`` inside
    the block; what C code buffered meanwhile is flushed there before they are restored."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            for fd in saved:
                os.dup2(null, fd)
        finally:
            os.close(null)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers (a pipe's stdout is fully buffered)
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)


with quiet_output():
    import pybullet as p

Vec = Sequence[float] | np.ndarray
"""A vector of floats: a sequence or a 1-D array."""
Pose = tuple[Vec, Vec]
#: Environment variables that name a display (the PyBullet GUI needs one).
DISPLAY_VARIABLES: tuple[str, ...] = ("DISPLAY", "WAYLAND_DISPLAY")


def has_display() -> bool:
    """Whether a display is set (`DISPLAY_VARIABLES`)."""
    return any(os.environ.get(v) for v in DISPLAY_VARIABLES)


class PyBulletSim:
    """A PyBullet physics client with bodies addressed by name.

    Args:
        gui: open the PyBullet GUI instead of DIRECT (headless) mode.
    """

    def __init__(self, gui: bool = False) -> None:
        if gui and not has_display():  # PyBullet would end the process, with no exception
            raise ValueError(
                "the PyBullet GUI needs a display and none is set (no "
                f"{' or '.join(DISPLAY_VARIABLES)}): set DISPLAY (e.g. run under xvfb-run) or use "
                "DIRECT mode (gui=False)"
            )
        mode = p.GUI if gui else p.DIRECT
        self._cid: int = p.connect(mode)
        if self._cid < 0:
            raise RuntimeError("could not connect to PyBullet")
        self.gui = gui
        self._bodies: dict[str, int] = {}
        self._shape_cache: dict[tuple[Any, ...], tuple[int, int]] = {}
        self._zero_velocities: dict[int, list[list[float]]] = {}
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._cid)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=self._cid)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self._cid)

    # -- lifecycle -------------------------------------------------------------------------------
    @property
    def client_id(self) -> int:
        """The PyBullet client id (for tests that cross-check against raw PyBullet)."""
        return self._cid

    @property
    def closed(self) -> bool:
        return self._cid < 0

    def close(self) -> None:
        """Disconnect; safe to call more than once."""
        if self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:  # already gone (e.g. GUI window closed by the user)
                pass
            self._cid = -1
            self._bodies.clear()
            self._shape_cache.clear()

    def __del__(self) -> None:  # best effort; envs call close() explicitly
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    # -- bodies ----------------------------------------------------------------------------------
    def body(self, name: str) -> int:
        """PyBullet unique id of the body called `name`."""
        try:
            return self._bodies[name]
        except KeyError:
            raise ValueError(f"no body {name!r}; have {sorted(self._bodies)}") from None

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(self._bodies)

    def _register(self, name: str, uid: int) -> int:
        if name in self._bodies:
            raise ValueError(f"a body called {name!r} already exists")
        self._bodies[name] = uid
        return uid

    def load_urdf(
        self,
        name: str,
        file_name: str,
        base_position: Vec,
        base_orientation: Vec = (0.0, 0.0, 0.0, 1.0),
        fixed_base: bool = True,
    ) -> int:
        """Load a URDF (path relative to `pybullet_data` or absolute) as body `name`."""
        uid = p.loadURDF(
            file_name,
            basePosition=list(base_position),
            baseOrientation=list(base_orientation),
            useFixedBase=fixed_base,
            flags=p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
            physicsClientId=self._cid,
        )
        return self._register(name, uid)

    def _shapes(
        self, kind: str, dims: tuple[float, ...], rgba: Sequence[float], ghost: bool
    ) -> tuple[int, int]:
        """(collision, visual) shape ids of one primitive, created once per distinct shape."""
        key = (kind, tuple(round(d, 4) for d in dims), tuple(rgba), ghost)
        if key in self._shape_cache:
            return self._shape_cache[key]
        cid, color = self._cid, list(rgba)
        vis_kw: dict[str, Any]
        col_kw: dict[str, Any]
        if kind == "box":
            vis_kw = col_kw = {"halfExtents": list(dims)}
            geom = p.GEOM_BOX
        elif kind in ("cylinder", "capsule"):
            r, h = dims
            vis_kw, col_kw = {"radius": r, "length": h}, {"radius": r, "height": h}
            geom = p.GEOM_CYLINDER if kind == "cylinder" else p.GEOM_CAPSULE
        elif kind == "sphere":
            vis_kw = col_kw = {"radius": dims[0]}
            geom = p.GEOM_SPHERE
        else:
            raise ValueError(f"unknown shape {kind!r}; expected box, cylinder, capsule or sphere")
        vis = p.createVisualShape(geom, rgbaColor=color, physicsClientId=cid, **vis_kw)
        col = -1 if ghost else p.createCollisionShape(geom, physicsClientId=cid, **col_kw)
        self._shape_cache[key] = (col, vis)
        return col, vis

    def create_shape(
        self,
        name: str,
        kind: str,
        dims: Sequence[float],
        position: Vec,
        orientation: Vec = (0.0, 0.0, 0.0, 1.0),
        rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
        ghost: bool = False,
    ) -> int:
        """A static (mass 0) body of one primitive shape; returns its unique id.

        Args:
            kind: ``box`` (dims = half extents x, y, z), ``cylinder`` / ``capsule``
                (dims = radius, length of the axis segment along local z) or ``sphere``
                (dims = radius). Metres.
            ghost: visual only, no collision shape (distance queries ignore it).
        """
        col, vis = self._shapes(kind, tuple(float(d) for d in dims), tuple(rgba), ghost)
        uid = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=list(position),
            baseOrientation=list(orientation),
            physicsClientId=self._cid,
        )
        return self._register(name, uid)

    # -- kinematic state -------------------------------------------------------------------------
    def set_pose(self, uid: int, position: Vec, orientation: Vec) -> None:
        """Teleport body `uid` to `position` (m) and `orientation` (quaternion), world frame."""
        p.resetBasePositionAndOrientation(uid, position, orientation, physicsClientId=self._cid)

    def set_poses(
        self, uids: Sequence[int], poses: Sequence[Pose], only: Sequence[bool] | None = None
    ) -> None:
        """Teleport bodies `uids[i]` to `poses[i]` = (position m, quaternion), world frame;
        with `only`, just the bodies where ``only[i]`` is true."""
        reset, cid = p.resetBasePositionAndOrientation, self._cid
        if only is None:
            for uid, (pos, orn) in zip(uids, poses, strict=True):
                reset(uid, pos, orn, physicsClientId=cid)
            return
        for uid, (pos, orn), write in zip(uids, poses, only, strict=False):
            if write:
                reset(uid, pos, orn, physicsClientId=cid)

    def set_joint_states(self, uid: int, joints: list[int], positions: Sequence[float]) -> None:
        """Set joint positions (rad) of body `uid` at rest, in one `resetJointStatesMultiDof`
        call (the same link transforms as one `resetJointState` per joint)."""
        zeros = self._zero_velocities.get(len(joints))
        if zeros is None:
            zeros = self._zero_velocities.setdefault(len(joints), [[0.0] for _ in joints])
        p.resetJointStatesMultiDof(
            uid, joints, [[v] for v in positions], zeros, physicsClientId=self._cid
        )

    def link_pose(self, uid: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World (position (3,) m, quaternion (4,)) of link `link` of body `uid`."""
        st = p.getLinkState(uid, link, computeForwardKinematics=True, physicsClientId=self._cid)
        return np.array(st[4]), np.array(st[5])

    def joint_limits(self, uid: int, joints: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) position limits (rad) of `joints` of body `uid`, from its URDF."""
        info = [p.getJointInfo(uid, j, physicsClientId=self._cid) for j in joints]
        return np.array([i[8] for i in info]), np.array([i[9] for i in info])

    def inverse_kinematics(
        self,
        uid: int,
        link: int,
        position: Vec,
        orientation: Vec | None,
        **kwargs: Any,
    ) -> np.ndarray:
        """`p.calculateInverseKinematics` for body `uid` (all movable joints, radians);
        position only when `orientation` is None."""
        if orientation is not None:
            kwargs["targetOrientation"] = list(orientation)
        q = p.calculateInverseKinematics(
            uid, link, list(position), physicsClientId=self._cid, **kwargs
        )
        return np.array(q)

    # -- distance queries ------------------------------------------------------------------------
    def min_distance(self, body_a: int, body_b: int, max_distance_m: float) -> float:
        """Smallest signed distance (m) between two bodies, or `max_distance_m` if farther.

        Uses `getClosestPoints` with a distance threshold, so far pairs cost little. Negative
        values are penetration depths.
        """
        d = max_distance_m
        for pt in p.getClosestPoints(body_a, body_b, max_distance_m, physicsClientId=self._cid):
            if pt[8] < d:
                d = pt[8]
        return d

    def min_distance_to_any(self, body: int, others: Sequence[int], max_distance_m: float) -> float:
        """Smallest `min_distance` (m) from `body` to any of `others`, capped at `max_distance_m`
        (each query's threshold is the smallest distance found so far)."""
        d = max_distance_m
        for other in others:
            d = min(d, self.min_distance(body, other, d))
        return d

    # -- rendering -------------------------------------------------------------------------------
    def render(
        self,
        width: int,
        height: int,
        target: Sequence[float],
        distance: float,
        yaw_deg: float,
        pitch_deg: float,
        fov_deg: float = 55.0,
    ) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 from an orbit camera around `target` (m)."""
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(target),
            distance=distance,
            yaw=yaw_deg,
            pitch=pitch_deg,
            roll=0.0,
            upAxisIndex=2,
            physicsClientId=self._cid,
        )
        proj = p.computeProjectionMatrixFOV(
            fov=fov_deg, aspect=width / height, nearVal=0.05, farVal=10.0, physicsClientId=self._cid
        )
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=p.ER_TINY_RENDERER,
            lightDirection=[0.6, -0.4, 1.0],
            shadow=0,
            physicsClientId=self._cid,
        )
        img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(img[:, :, :3])
