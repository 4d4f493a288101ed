"""`HumanAgent`: the person of an env — the episode's true motion, what the sensor reports of it,
and the capsule body (`reach_envs.capsules`) that shows it in the simulation.

Frames: world frame, metres, z up; frame ``k`` is env step ``k`` (one sensor frame, ``t[k]``
seconds after the reach's first frame). The observed motion is the truth plus the sensor's error
of each frame (noise, dropouts as NaN), so a change of the true motion mid-episode (a re-target,
a velocity command) keeps each frame's sensor error.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict

import numpy as np

from human_models.body import BodyModel, BodyMotion, skeleton_from_hand
from human_models.data import N_JOINTS, ReachTrajectory
from human_models.ergonomics import physical_workload
from human_models.layouts import Layout
from human_models.synthesis import fitts_duration_s, minimum_jerk_retarget
from reach_envs.capsules import CapsuleHuman, pelvis_point
from reach_envs.sim import PyBulletSim

#: Approach speed (m/s) toward a new goal above which a re-target keeps the hand's momentum (its
#: duration from the speed); below it the duration follows Fitts' law from rest.
_MOVING_M_S = 0.05

#: PWL of the executed reaches this process has scored, by content: an unchanged replayed reach
#: has the same skeleton every time, so its workload is computed once (least recently used out)
_PWL_CACHE: OrderedDict[bytes, float] = OrderedDict()
_PWL_CACHE_SIZE = 4096


class HumanAgent:
    """The person in one env; `begin` loads an episode's reach.

    Attributes (of the current episode):
        t: (n,) frame times in seconds since the reach's first frame.
        hand: (n, 3) true hand positions (m); joints: (n, 13, 3) the true skeleton (m).
        observed_hand: (n, 3) sensor hand frames (NaN on dropouts);
            observed_joints: (n, 13, 3) sensor skeleton frames, or None.
        body: the person's `BodyModel`; base: (3,) floor point below the shoulders (m);
            pelvis: (3,) hip midpoint (m).
        retargeted: the hand has re-targeted (`retarget`) in this episode.
    """

    def __init__(self, sim: PyBulletSim, layout: Layout) -> None:
        self.layout = layout
        self.capsules = CapsuleHuman(sim)
        self._sim = sim
        self.t: np.ndarray = np.zeros(1)
        self.hand = np.zeros((1, 3))
        self.joints = np.zeros((1, N_JOINTS, 3))
        self.observed_hand = self.hand
        self.observed_joints: np.ndarray | None = None
        self._res_hand = np.zeros((1, 3))
        self._res_joints: np.ndarray | None = None
        self.body = BodyModel.from_height(1.75, hand_side=layout.hand_side)
        self.base = np.zeros(3)
        self.pelvis = np.zeros(3)
        self.elbow_habit_rad = 0.0
        self._motion: BodyMotion | None = None  # the skeleton of a changed motion
        self.retargeted = False
        self._seg_src: np.ndarray | None = None  # hand path segment lengths (`path_length_m`)
        self._seg, self._seg_n = np.zeros(0), 0

    @property
    def n_frames(self) -> int:
        """n, the frames of the current reach (a re-target changes it)."""
        return self.hand.shape[0]

    def begin(self, truth: ReachTrajectory, observed: ReachTrajectory) -> None:
        """Load an episode: the true reach and its sensor observation (frames of both kept up
        to the shorter one); the body, base and elbow habit from ``truth.meta`` (defaults: a
        1.75 m person of the layout's hand side at the start's base)."""
        lay = self.layout
        n = min(len(truth), len(observed))
        self.t = np.asarray(observed.t[:n] - observed.t[0], dtype=np.float64)
        meta = truth.meta
        self.body = BodyModel.from_height(
            float(meta.get("height_m", 1.75)), hand_side=meta.get("hand_side", lay.hand_side)
        )
        start = max(int(truth.start), 0)
        self.base = np.asarray(meta.get("base", lay.human_bases[start]), dtype=np.float64)
        self.elbow_habit_rad = float(meta.get("elbow_habit_rad", 0.0))
        hand = np.array(truth.hand[:n], dtype=np.float64)
        joints = truth.joints[:n] if truth.joints is not None else self.skeleton(hand).joints
        self.hand = hand
        self.joints = np.array(joints, dtype=np.float64)
        self.observed_hand = np.array(observed.hand[:n], dtype=np.float64)
        obs_joints = observed.joints
        self.observed_joints = None if obs_joints is None else np.array(obs_joints[:n])
        self._res_hand = self.observed_hand - hand
        self._res_joints = None if self.observed_joints is None else self.observed_joints - joints
        self._motion = None
        self.retargeted = False
        hip_m = self.body.hip_height_m(lay.posture)
        self.pelvis = pelvis_point(self.joints[0], self.base, lay.posture, hip_m)
        self.capsules.set_motion(self.joints, self.pelvis, self.body.hand_side)

    def skeleton(self, hand: np.ndarray) -> BodyMotion:
        """The person's skeleton following the hand path `hand` (T, 3) m."""
        return skeleton_from_hand(
            hand,
            self.body,
            self.base,
            posture=self.layout.posture,
            elbow_habit_rad=self.elbow_habit_rad,
        )

    # -- changing the motion mid-episode ---------------------------------------------------------
    def retarget(
        self, k: int, goal_m: np.ndarray, dt_s: float, not_before_s: float, width_m: float
    ) -> None:
        """End the reach at `goal_m` (3,) instead: a minimum-jerk path from the hand's state at
        frame `k` (position, and velocity and acceleration by finite differences) to rest at the
        goal, arriving no earlier than `not_before_s` seconds after frame `k`.

        Moving toward the goal (faster than 5 cm/s), the duration is ``(5/3)·D/v`` clipped to
        [0.2, 1.5] s (a quintic from speed v toward a point D away stops without overshoot for
        1 <= T·v/D <= 2.5 in the 1-D case); otherwise Fitts' time for a target `width_m` wide.
        """
        h, dt = self.hand, dt_s
        v0 = (h[k] - h[k - 1]) / dt if k >= 1 else np.zeros(3)
        a0 = (h[k] - 2 * h[k - 1] + h[k - 2]) / dt**2 if k >= 2 else np.zeros(3)
        dist = float(np.linalg.norm(goal_m - h[k]))
        v_along = float(v0 @ (goal_m - h[k])) / max(dist, 1e-9)
        if v_along > _MOVING_M_S:
            dur = float(np.clip(5.0 / 3.0 * dist / v_along, 0.2, 1.5))
        else:
            dur = fitts_duration_s(dist, width_m)
        m = max(2, math.ceil(max(dur, not_before_s) / dt))
        pos, _ = minimum_jerk_retarget(h[k], v0, a0, goal_m, m * dt, np.arange(1, m + 1) * dt)
        self._replace_motion(k, np.vstack([h[: k + 1], pos]))
        self.t = np.arange(self.n_frames) * dt
        self.retargeted = True

    def steer(self, k: int, velocity_m_s: np.ndarray, dt_s: float) -> None:
        """Move the hand from frame `k` at `velocity_m_s` (3,) for one frame and hold it there:
        frames ``k + 1..`` become ``hand[k] + velocity·dt`` (no-op at the last frame)."""
        if k + 1 >= self.n_frames:
            return
        self.hand[k + 1 :] = self.hand[k] + velocity_m_s * dt_s
        self._replace_motion(k, self.hand)

    def _replace_motion(self, k: int, hand: np.ndarray) -> None:
        """Make `hand` the true motion from frame ``k + 1``: the skeleton follows it, the
        observation is the new truth plus each frame's sensor error (zero on new frames)."""
        motion = self.skeleton(hand)
        n = hand.shape[0]
        r = min(n, self._res_hand.shape[0])
        res_h = np.zeros((n, 3))
        res_h[:r] = self._res_hand[:r]
        self._res_hand = res_h
        self.observed_hand = hand + res_h
        if self._res_joints is not None:
            res_j = np.zeros((n, N_JOINTS, 3))
            res_j[:r] = self._res_joints[:r]
            self._res_joints = res_j
            self.observed_joints = motion.joints + res_j
        self.hand, self.joints, self._motion = hand, motion.joints, motion
        self.capsules.set_motion(self.joints, self.pelvis, self.body.hand_side, start=k + 1)

    # -- per step --------------------------------------------------------------------------------
    def show(self, k: int) -> None:
        """Put the capsule body at frame `k` (the last frame after the reach's end)."""
        self.capsules.show(k)

    def deliver(self, k: int, with_joints: bool) -> dict[str, np.ndarray]:
        """Sensor frames arriving at step `k` (one per step): ``t`` (1,) s, ``hand`` (1, 3) m
        (NaN on dropouts), ``recorded`` (1,) bool and, `with_joints` and observed, ``joints``
        (1, 13, 3) m. After the reach's last frame the recording has ended: the frame is a
        placeholder without data (NaN positions, ``recorded`` False) at the step's time, one
        frame period after the last, which keeps the info's shapes the same at every step;
        predictors are not fed it (`baselines.wrappers.frames_from_info`). Copies."""
        joints = self.observed_joints if with_joints else None
        n = self.n_frames
        if k < n:
            frames = {
                "t": self.t[k : k + 1].copy(),
                "hand": self.observed_hand[k : k + 1].copy(),
                "recorded": np.ones(1, dtype=bool),
            }
            if joints is not None:
                frames["joints"] = joints[k : k + 1].copy()
            return frames
        period = float(self.t[-1] - self.t[-2]) if n >= 2 else 0.0
        frames = {
            "t": np.array([self.t[-1] + (k - n + 1) * period]),
            "hand": np.full((1, 3), np.nan),
            "recorded": np.zeros(1, dtype=bool),
        }
        if joints is not None:
            frames["joints"] = np.full((1, N_JOINTS, 3), np.nan)
        return frames

    def hand_at(self, k: int) -> np.ndarray:
        """(3,) true hand position (m) at frame `k` (clamped to the reach)."""
        return self.hand[min(k, self.n_frames - 1)].copy()

    def arm_uids(self, reaching_arm: bool) -> tuple[int, ...]:
        """Unique ids of the arm and hand capsules, without the reaching arm's if not
        `reaching_arm`."""
        caps = self.capsules
        return caps.arm_uids if reaching_arm else caps.other_arm_uids

    def path_length_m(self, k: int) -> float:
        """True hand path (m) over frames ``0..k`` (clamped to the reach).

        Segment lengths are computed once each (frames up to the current step never change;
        a new hand array, e.g. after a re-target, recomputes them) and summed with the same
        values and order as ``norm(diff(h)).sum()``, so the result is bit-identical."""
        m = min(k, self.n_frames - 1)
        h = self.hand
        if h is not self._seg_src or self._seg.shape[0] < m:
            self._seg = np.zeros(max(2 * self.n_frames, m, 1))
            self._seg_n = 0
            self._seg_src = h
        if self._seg_n == m - 1:  # the usual step: one new segment (same rounding as `norm`)
            x1, y1, z1 = h[m].tolist()
            x0, y0, z0 = h[m - 1].tolist()
            dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
            self._seg[m - 1] = math.sqrt(dx * dx + dy * dy + dz * dz)
            self._seg_n = m
        elif self._seg_n < m:
            lo = self._seg_n
            self._seg[lo:m] = np.linalg.norm(np.diff(h[lo : m + 1], axis=0), axis=1)
            self._seg_n = m
        return float(self._seg[:m].sum()) if m > 0 else 0.0

    def physical_workload(self) -> float:
        """PWL of the executed reach (`human_models.ergonomics.physical_workload`)."""
        n = self.n_frames
        if self._motion is not None:
            return physical_workload(self._motion, self.t[:n], self.body)
        key = self._workload_key(n)
        pwl = _PWL_CACHE.get(key)
        if pwl is None:
            pwl = physical_workload(self.skeleton(self.hand[:n]), self.t[:n], self.body)
            _PWL_CACHE[key] = pwl
            if len(_PWL_CACHE) > _PWL_CACHE_SIZE:
                _PWL_CACHE.popitem(last=False)
        else:
            _PWL_CACHE.move_to_end(key)
        return pwl

    def _workload_key(self, n: int) -> bytes:
        """Everything the PWL of frames ``0..n-1`` is computed from (`skeleton`'s arguments, the
        times and the body), hashed."""
        h = hashlib.blake2b(digest_size=20)
        for a in (self.hand[:n], self.t[:n], self.base):
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        h.update(repr((self.body, self.layout.posture, self.elbow_habit_rad)).encode())
        return h.digest()
