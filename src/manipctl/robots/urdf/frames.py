"""The frames of a URDF arm (issue 41): a frame's spec with a tool offset, its pose,
Jacobian and drift from the chain's kernels, the reach ball, and the arm measured by
its tool's pose (:class:`FrameMethods`, a part of :class:`UrdfRobot`)."""

from __future__ import annotations

from pathlib import Path
from typing import Self

import numpy as np

from ...errors import InputError
from .. import chain
from ..base import _vec


class FrameMethods:
    """The frame methods of :class:`~manipctl.robots.urdf.UrdfRobot`."""

    def frame_placement(self, frame: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """(j, R (3, 3), t (3,)) of a frame on a moving body: the joint j (0-based)
        whose body carries it, and the frame's rotation and origin in that joint's
        frame. Default: the tip frame."""
        frame = self.info.get("tip") if frame is None else frame
        m = self._pin_model
        if not isinstance(frame, str) or not m.existFrame(frame):
            name = self.info.get("example") or Path(str(self.info.get("source", "?"))).name
            raise InputError(f"frame: no frame named {frame!r} on {name}")
        f = m.frames[m.getFrameId(frame)]
        j = int(f.parentJoint) - 1
        if j < 0:
            raise InputError(f"frame: {frame!r} is on the fixed base; a payload needs a frame on a moving link")
        return j, np.array(f.placement.rotation), np.array(f.placement.translation)

    @property
    def kinematic_rows(self) -> int:
        """Rows of Y_k and Ĵ: the task's position rows (3 for the pose task, whose
        rotation rows do not depend on the translations theta_k)."""
        return 3 if self.params[chain.TASK] == chain.TASK_POSE else self.m

    def pose_task(self, frame: str | None = None, tool=None) -> Self:
        """This arm measured by its pose: the task is ``frame`` (default: the tip) with
        ``tool`` = (R (3, 3), t (3,) m), a fixed offset in the frame's coordinates, and
        x = [p (3) m, vec R (9), row-major] (m = 12), dx = J dq = [v, vec([w]x R)]
        exactly: what a pose sensor (motion capture, a calibrated camera) reads of the
        tool. The last kinematic parameters (the tip translation) become the frame's
        origin with the tool in the carrying joint's frame; the dynamics are this
        arm's."""
        spec = self.frame_spec(frame, tool)
        j = int(spec[0])
        if j < 0:
            raise InputError(f"frame: {frame!r} is on the fixed base; a pose task needs a frame on a moving link")
        p = self._core()
        p[chain.TASK], p[chain.AX0], p[chain.AX1] = chain.TASK_POSE, 0, 0
        p[chain.TIP] = j
        p[chain.TIP_R : chain.TIP_R + 9] = spec[1:10]
        p[chain.TIP_T : chain.TIP_T + 3] = spec[10:13]
        info = dict(self.info, task="pose", tip=frame if frame is not None else self.info.get("tip"))
        if tool is not None:
            Rt, tt = (np.asarray(a, dtype=float) for a in tool)
            info["tool"] = {"R": Rt.tolist(), "t": tt.tolist()}
        return self._carry(type(self)(self._finish(p), self.n, 12, self.joint_names, info))

    def task_frame_spec(self) -> np.ndarray:
        """The (13,) frame spec (:meth:`frame_spec`) of the task's tip: its joint, then
        its rotation and origin in that joint's frame (with the tool of :meth:`pose_task`)."""
        p = self.params
        return np.concatenate([[p[chain.TIP]], p[chain.TIP_R : chain.TIP_R + 9], p[chain.TIP_T : chain.TIP_T + 3]])

    def task_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), x (3,) m) of the task's tip at q (the tool of :meth:`pose_task`)."""
        R, x = np.empty((3, 3)), np.empty(3)
        chain.chain_frame_pose(_vec("q", q, self.n), self.thread_data(), self.task_frame_spec(), R, x)
        return R, x

    def tool(self):
        """The tool of :meth:`pose_task` as (R (3, 3), t (3,) m) in the tip frame, or None."""
        t = self.info.get("tool")
        return None if t is None else (np.asarray(t["R"], dtype=float), np.asarray(t["t"], dtype=float))

    def frame_names(self) -> list[str]:
        """The frames of the URDF (links, joints and fixed frames), in its order."""
        return [f.name for f in self._pin_model.frames][1:]  # [0] is Pinocchio's universe

    def frame_spec(self, frame: str | None = None, tool=None) -> np.ndarray:
        """The (13,) spec the pose kernels take (``chain.FRAME_SPEC_SIZE``): the joint
        (0-based, -1: the base) whose body carries ``frame`` (default: the tip), then
        the rotation (9) and origin (3) in that joint's frame of the frame composed
        with ``tool`` = (R (3, 3), t (3,) m), a fixed offset in the frame's coordinates
        (default: none)."""
        frame = self.info.get("tip") if frame is None else frame
        m = self._pin_model
        if not isinstance(frame, str) or not m.existFrame(frame):
            raise InputError(f"frame: {frame!r} is not a frame of this URDF; it has {', '.join(self.frame_names())}")
        f = m.frames[m.getFrameId(frame)]
        R, t = np.array(f.placement.rotation), np.array(f.placement.translation)
        if tool is not None:
            try:
                Rt, tt = (np.asarray(a, dtype=float) for a in tool)
            except (TypeError, ValueError):
                raise InputError("tool: expected (R (3, 3), t (3,) m), the tool's offset in the frame") from None
            if Rt.shape != (3, 3) or tt.shape != (3,) or not (np.all(np.isfinite(Rt)) and np.all(np.isfinite(tt))):
                raise InputError(f"tool: expected a finite R of shape (3, 3) and t of shape (3,), got shapes "
                                 f"{Rt.shape} and {tt.shape}")  # fmt: skip
            if not np.allclose(Rt @ Rt.T, np.eye(3), atol=1e-9) or np.linalg.det(Rt) < 0:
                raise InputError("tool: expected R a rotation (R R^T = I within 1e-9, det R = 1)")
            R, t = R @ Rt, t + R @ tt
        return np.concatenate([[int(f.parentJoint) - 1], R.ravel(), t])

    def frame_pose(self, q, frame: str | None = None, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), x (3,) m): the world rotation and origin of ``frame`` (with
        ``tool``, :meth:`frame_spec`) at q (n,) rad."""
        R, x = np.empty((3, 3)), np.empty(3)
        chain.chain_frame_pose(_vec("q", q, self.n), self.thread_data(), self.frame_spec(frame, tool), R, x)
        return R, x

    def reach(self, frame: str | None = None, tool=None) -> tuple[np.ndarray, float]:
        """(c (3,) m, r m): a ball the origin of ``frame`` (with ``tool``) never leaves,
        whatever q: centred on joint 1's origin, of radius the sum of the distances
        between consecutive joint origins up to the frame's joint and of the frame's
        offset from that joint (each fixed in its link; the triangle inequality). A
        pose outside it is out of reach; one inside may still be (joint limits, the
        orientation)."""
        spec = self.frame_spec(frame, tool)
        j = int(spec[0])
        m = self._pin_model
        if j < 0:  # a frame on the base: it is where it is
            return spec[10:13].copy(), 0.0
        c = np.array(m.jointPlacements[1].translation)
        r = sum(float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(2, j + 2))
        return c, r + float(np.linalg.norm(spec[10:13]))

    def frame_jacobian(self, q, frame: str | None = None, tool=None) -> np.ndarray:
        """J (6, n): [v; omega] = J dq, the frame origin's velocity (m/s) and the
        frame's angular velocity (rad/s), both in world coordinates (Pinocchio's
        LOCAL_WORLD_ALIGNED; linear rows first)."""
        J = np.empty((6, self.n))
        chain.chain_frame_jacobian(_vec("q", q, self.n), self.thread_data(), self.frame_spec(frame, tool), J)
        return J

    def frame_drift(self, q, dq, frame: str | None = None, tool=None) -> np.ndarray:
        """dJ/dt dq (6,): the frame origin's acceleration (m/s^2) and the frame's angular
        acceleration (rad/s^2) at ddq = 0, world-aligned (so [a; alpha] = J ddq + this)."""
        out = np.empty(6)
        chain.chain_frame_drift(_vec("q", q, self.n), _vec("dq", dq, self.n), self.thread_data(),
                                self.frame_spec(frame, tool), out)  # fmt: skip
        return out

