"""`PyBulletSim`: the one object that owns a PyBullet client (panda-gym style).

Every env owns its own client (DIRECT mode unless ``render_mode="human"``); the global default
client is never used. Bodies are addressed by name. Units: metres, radians, world frame z-up;
orientations are quaternions (x, y, z, w).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pybullet as p
import pybullet_data


class PyBulletSim:
    """A PyBullet physics client with bodies addressed by name.

    Args:
        gui: open the PyBullet GUI instead of DIRECT (headless) mode.
        timestep_s: physics time step in seconds (only used by `step`, which the envs do not
            need: every body is driven kinematically).
    """

    def __init__(self, gui: bool = False, timestep_s: float = 1.0 / 240.0) -> None:
        mode = p.GUI if gui else p.DIRECT
        self._cid: int = p.connect(mode)
        if self._cid < 0:
            raise RuntimeError("could not connect to PyBullet")
        self.gui = gui
        self.timestep_s = float(timestep_s)
        self._bodies: dict[str, int] = {}
        self._shape_cache: dict[tuple[Any, ...], tuple[int, int]] = {}
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._cid)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=self._cid)
        p.setTimeStep(self.timestep_s, physicsClientId=self._cid)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self._cid)

    # -- lifecycle -------------------------------------------------------------------------------
    @property
    def client_id(self) -> int:
        """The PyBullet client id (for advanced use; prefer the methods)."""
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

    def step(self) -> None:
        """Advance the physics by one `timestep_s` (not used by the kinematic envs)."""
        p.stepSimulation(physicsClientId=self._cid)

    # -- bodies ----------------------------------------------------------------------------------
    def body(self, name: str) -> int:
        """PyBullet unique id of the body called `name`."""
        try:
            return self._bodies[name]
        except KeyError:
            raise ValueError(f"no body {name!r}; have {sorted(self._bodies)}") from None

    def has_body(self, name: str) -> bool:
        return name in self._bodies

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(self._bodies)

    def _register(self, name: str, uid: int) -> int:
        if name in self._bodies:
            raise ValueError(f"a body called {name!r} already exists")
        self._bodies[name] = uid
        return uid

    def remove_body(self, name: str) -> None:
        uid = self._bodies.pop(name)
        p.removeBody(uid, physicsClientId=self._cid)

    def load_urdf(
        self,
        name: str,
        file_name: str,
        base_position: Sequence[float],
        base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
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

    def _shapes(self, kind: str, dims: tuple[float, ...], rgba: Sequence[float], ghost: bool):
        key = (kind, tuple(round(d, 4) for d in dims), tuple(rgba), ghost)
        if key in self._shape_cache:
            return self._shape_cache[key]
        cid = self._cid
        if kind == "box":
            half = list(dims)
            vis = p.createVisualShape(
                p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=cid
            )
            col = (
                -1
                if ghost
                else p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            )
        elif kind == "cylinder":
            r, h = dims
            vis = p.createVisualShape(
                p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=list(rgba), physicsClientId=cid
            )
            col = -1
            if not ghost:
                col = p.createCollisionShape(
                    p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=cid
                )
        elif kind == "capsule":
            r, h = dims
            vis = p.createVisualShape(
                p.GEOM_CAPSULE, radius=r, length=h, rgbaColor=list(rgba), physicsClientId=cid
            )
            col = (
                -1
                if ghost
                else p.createCollisionShape(p.GEOM_CAPSULE, radius=r, height=h, physicsClientId=cid)
            )
        elif kind == "sphere":
            (r,) = dims
            vis = p.createVisualShape(
                p.GEOM_SPHERE, radius=r, rgbaColor=list(rgba), physicsClientId=cid
            )
            col = -1
            if not ghost:
                col = p.createCollisionShape(p.GEOM_SPHERE, radius=r, physicsClientId=cid)
        else:  # pragma: no cover - internal
            raise ValueError(f"unknown shape kind {kind!r}")
        self._shape_cache[key] = (col, vis)
        return col, vis

    def create_shape(
        self,
        name: str,
        kind: str,
        dims: Sequence[float],
        position: Sequence[float],
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
        ghost: bool = False,
    ) -> int:
        """A static (mass 0) body of one primitive shape.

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
    def set_base_pose(
        self, name: str, position: Sequence[float], orientation: Sequence[float]
    ) -> None:
        """Teleport body `name` (position in metres, quaternion x, y, z, w; world frame)."""
        p.resetBasePositionAndOrientation(
            self._bodies[name], position, orientation, physicsClientId=self._cid
        )

    def base_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) m, quaternion (4,) x, y, z, w) of body `name`, world frame."""
        pos, orn = p.getBasePositionAndOrientation(self._bodies[name], physicsClientId=self._cid)
        return np.array(pos), np.array(orn)

    def set_joint_positions(
        self, name: str, joints: Sequence[int], positions: Sequence[float]
    ) -> None:
        """Set joint positions (radians) of body `name` kinematically (velocities zero)."""
        uid, cid = self._bodies[name], self._cid
        for j, q in zip(joints, positions, strict=True):
            p.resetJointState(uid, j, q, physicsClientId=cid)

    def joint_positions(self, name: str, joints: Sequence[int]) -> np.ndarray:
        states = p.getJointStates(self._bodies[name], list(joints), physicsClientId=self._cid)
        return np.array([s[0] for s in states])

    def link_pose(self, name: str, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World (position (3,) m, quaternion (4,)) of link `link` of body `name`."""
        st = p.getLinkState(
            self._bodies[name], link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return np.array(st[4]), np.array(st[5])

    def num_joints(self, name: str) -> int:
        return p.getNumJoints(self._bodies[name], physicsClientId=self._cid)

    def joint_info(self, name: str, joint: int) -> tuple:
        return p.getJointInfo(self._bodies[name], joint, physicsClientId=self._cid)

    def inverse_kinematics(
        self,
        name: str,
        link: int,
        position: Sequence[float],
        orientation: Sequence[float] | None,
        **kwargs: Any,
    ) -> np.ndarray:
        """`p.calculateInverseKinematics` for body `name` (all movable joints, radians);
        position only when `orientation` is None."""
        if orientation is not None:
            kwargs["targetOrientation"] = list(orientation)
        q = p.calculateInverseKinematics(
            self._bodies[name], link, list(position), physicsClientId=self._cid, **kwargs
        )
        return np.array(q)

    # -- distance queries ------------------------------------------------------------------------
    def min_distance(
        self,
        body_a: int,
        body_b: int,
        max_distance_m: float,
        link_a: int | None = None,
    ) -> float:
        """Smallest signed distance (m) between two bodies, or `max_distance_m` if farther.

        Uses `getClosestPoints` with a distance threshold, so far pairs cost little. Negative
        values are penetration depths. Body ids come from `body`.
        """
        if link_a is None:
            pts = p.getClosestPoints(body_a, body_b, max_distance_m, physicsClientId=self._cid)
        else:
            pts = p.getClosestPoints(
                body_a, body_b, max_distance_m, linkIndexA=link_a, physicsClientId=self._cid
            )
        d = max_distance_m
        for pt in pts:
            if pt[8] < d:
                d = pt[8]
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


def sphere_thresholds(radii_a: np.ndarray, radii_b: np.ndarray, gap_m: float) -> np.ndarray:
    """(n_a, n_b) squared centre distances (m²) below which sphere a_i and sphere b_j may be
    closer than `gap_m`: ``(r_a + r_b + gap)²``. Input for `spheres_near`."""
    return (radii_a[:, None] + radii_b[None, :] + float(gap_m)) ** 2


def spheres_near(centers_a: np.ndarray, centers_b: np.ndarray, thresholds: np.ndarray) -> list:
    """Per sphere b_j (list of bools): does any sphere a_i come within the gap of
    `sphere_thresholds`? False means every point in b_j is at least that gap from every a_i.

    Args:
        centers_a: (n_a, 3) m. centers_b: (n_b, 3) m. thresholds: (n_a, n_b) m².
    """
    diff = centers_a[:, None, :] - centers_b[None, :, :]
    return (np.einsum("abk,abk->ab", diff, diff) < thresholds).any(axis=0).tolist()
