"""Wrist controller: 8-D actions -> a wrist pose target -> arm joint targets through mink IK."""

from __future__ import annotations

import logging

import mink
import mujoco
import numpy as np

from teleop.ik_config import IKConfig
from teleop.names import ARM_JOINTS, PALM_SITE

__all__ = ["IKConfig", "WristController", "quat_multiply"]

logger = logging.getLogger(__name__)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two wxyz quaternions."""
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return out


class WristController:
    """Keeps a wrist (palm site) target and solves arm joint targets for it with mink.

    The IK runs on an arm-only model whose palm site is welded where the hand puts it, so hand
    joints and free objects never enter the optimisation.

    Args:
        ik_model: Arm-only model from :func:`teleop.robot.build_ik_spec`.
        config: IK settings.
    """

    def __init__(self, ik_model: mujoco.MjModel, config: IKConfig) -> None:
        self.config = config
        self.model = ik_model
        self.configuration = mink.Configuration(ik_model)
        self.frame_task = mink.FrameTask(PALM_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        self.posture_task = mink.PostureTask(ik_model, cost=config.posture_cost)
        self.limits = [
            mink.ConfigurationLimit(ik_model),
            mink.VelocityLimit(ik_model, {name: config.max_joint_velocity for name in ARM_JOINTS}),
        ]
        self._low = np.asarray(config.workspace_low, dtype=np.float64)
        self._high = np.asarray(config.workspace_high, dtype=np.float64)
        self.target_pos: np.ndarray = np.zeros(3)
        self.target_quat: np.ndarray = np.array([1.0, 0.0, 0.0, 0.0])
        self.clamped = False
        self._lean = LeanSolve(self)

    def reset(self, q_arm: np.ndarray, posture: np.ndarray | None = None) -> None:
        """Sync to measured arm joints [rad]; the target becomes the current wrist pose."""
        self.configuration.update(np.asarray(q_arm, dtype=np.float64))
        self.posture_task.set_target(np.asarray(q_arm if posture is None else posture, dtype=np.float64))
        pose = self.wrist_pose()
        self.target_pos = pose.translation().copy()
        self.target_quat = pose.rotation().wxyz.copy()
        self.clamped = False

    def wrist_pose(self) -> mink.SE3:
        """The wrist pose of the IK's current joint solution."""
        return self.configuration.get_transform_frame_to_world(PALM_SITE, "site")

    def set_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Set an absolute wrist target (position [m], wxyz quaternion), clamped to the workspace."""
        pos = np.asarray(pos, dtype=np.float64)
        clipped = np.clip(pos, self._low, self._high)
        outside = bool(np.any(np.abs(clipped - pos) > 1e-9))
        if outside and not self.clamped:
            logger.warning(
                "Wrist target %s is outside the workspace [%s, %s]; clamped to %s",
                np.round(pos, 3),
                self._low,
                self._high,
                np.round(clipped, 3),
            )
        self.clamped = outside
        self.target_pos = clipped
        quat = np.asarray(quat, dtype=np.float64)
        self.target_quat = quat / np.linalg.norm(quat)

    def apply_delta(self, dpos: np.ndarray, dquat: np.ndarray) -> None:
        """Move the target by a world-frame translation [m] and a world-frame rotation (wxyz)."""
        self.set_target(self.target_pos + dpos, quat_multiply(dquat, self.target_quat))

    def solve(self, dt: float) -> np.ndarray:
        """Advance the IK toward the target over one control period ``dt`` [s]; return arm joints [rad].

        The same QP as ``mink.solve_ik`` with these tasks and limits, assembled and handed to DAQP in
        the same form (:class:`LeanSolve`: bitwise the same solution, a fraction of the Python)."""
        target = mink.SE3.from_rotation_and_translation(mink.SO3(self.target_quat), self.target_pos)
        self.frame_task.set_target(target)
        sub_dt = dt / self.config.iterations
        for _ in range(self.config.iterations):
            vel = self._lean.velocity(target.wxyz_xyz, sub_dt)
            self.configuration.integrate_inplace(vel, sub_dt)
        return self.configuration.q.copy()

    def solve_with_mink(self, dt: float) -> np.ndarray:
        """:meth:`solve` through ``mink.solve_ik`` itself (the reference the lean path is tested against)."""
        target = mink.SE3.from_rotation_and_translation(mink.SO3(self.target_quat), self.target_pos)
        self.frame_task.set_target(target)
        tasks = [self.frame_task, self.posture_task]
        sub_dt = dt / self.config.iterations
        for _ in range(self.config.iterations):
            vel = mink.solve_ik(
                self.configuration, tasks, sub_dt, self.config.solver, damping=self.config.damping, limits=self.limits
            )
            self.configuration.integrate_inplace(vel, sub_dt)
        return self.configuration.q.copy()

    def position_error(self) -> float:
        """Distance between the IK solution's wrist and the target [m]."""
        return float(np.linalg.norm(self.wrist_pose().translation() - self.target_pos))


class LeanSolve:
    """One step of ``mink.solve_ik`` for the wrist controller's own problem, without its generic plumbing.

    The frame task (with its Levenberg-Marquardt term), the posture task, the global damping, the
    configuration and velocity limits (both boxes on the step) make the same ``H``, ``c``, ``G``,
    ``h`` mink builds, handed to DAQP the way qpsolvers does; only the assembly is specialized
    (a fixed constraint matrix, preallocated buffers). ``tests/test_ik.py`` checks it against mink.
    """

    def __init__(self, wrist: WristController) -> None:
        import daqp
        from mink.lie import _lie_ops_c as native

        self._daqp, self._native = daqp, native
        cfg = wrist.configuration
        self.model, self.data = cfg.model, cfg.data
        self.site = self.model.site(PALM_SITE).id
        self.frame, self.posture = wrist.frame_task, wrist.posture_task
        self.damping, self.limits = wrist.config.damping, wrist.limits
        position, velocity = wrist.limits
        assert isinstance(position, mink.ConfigurationLimit) and isinstance(velocity, mink.VelocityLimit)
        self.joint_limit, self.speed_limit = position, velocity
        nv = self.model.nv
        blocks = []
        for p in (position.projection_matrix, velocity.projection_matrix):
            if p is not None:
                blocks += [p, -p]
        self.G = np.vstack(blocks)
        self.sense = np.zeros(len(self.G), dtype=np.intc)
        self.blower = np.full(len(self.G), -1e30)
        self.jac = np.empty((6, nv))
        self.dq_max, self.dq_min, self.perr = np.empty(nv), np.empty(nv), np.empty(nv)

    def velocity(self, target: np.ndarray, dt: float) -> np.ndarray:
        """The IK velocity for one sub-step of ``dt`` [s] towards the wrist pose ``target`` (wxyz_xyz)."""
        native, m, d = self._native, self.model, self.data
        self.frame_check()
        xmat, xpos = d.site_xmat[self.site], d.site_xpos[self.site]
        frame = native.xmat_xpos_to_wxyz_xyz(xmat, xpos)
        jac = self.jac
        mujoco.mj_jacSite(m, d, jac[:3], jac[3:], self.site)
        jac = native.se3_rotation_adjoint_from_xmat(xmat) @ jac
        error = native.se3_rminus(target, frame)
        jacobian = -native.se3_jlog(native.se3_inverse_multiply(target, frame)) @ jac
        ft = self.frame
        w_err = ft.cost * (-ft.gain * error)
        w_jac = ft.cost[:, None] * jacobian
        mu = ft.lm_damping * float(w_err @ w_err)
        pt = self.posture
        mujoco.mj_differentiatePos(m, self.perr, 1.0, pt.target_q, d.qpos)
        p_err = pt.cost * (-pt.gain * self.perr)
        p_jac = pt.cost[:, None] * np.eye(m.nv)
        mu += pt.lm_damping * float(p_err @ p_err)
        weights = np.vstack([w_jac, p_jac])
        hessian = weights.T @ weights
        c = -(np.concatenate([w_err, p_err]) @ weights)
        hessian.flat[:: m.nv + 1] += self.damping + mu
        pos, vel = self.joint_limit, self.speed_limit
        mujoco.mj_differentiatePos(m, self.dq_max, 1.0, d.qpos, pos.upper)
        mujoco.mj_differentiatePos(m, self.dq_min, 1.0, pos.lower, d.qpos)
        h = np.hstack(
            [pos.gain * self.dq_max[pos.indices], pos.gain * self.dq_min[pos.indices], dt * vel.limit, dt * vel.limit]
        )
        x, _, exitflag, _ = self._daqp.solve(hessian, c, self.G, h, self.blower, self.sense, primal_start=None)
        if exitflag <= 0:
            raise mink.exceptions.NoSolutionFound("daqp")
        return x / dt

    def frame_check(self) -> None:
        """mink's ``check_limits(safety_break=False)``: a warning when outside the joint limits."""
        if not self.joint_limit.indices.size:
            return
        q = self.data.qpos
        lo, hi = self.model.jnt_range[:, 0], self.model.jnt_range[:, 1]
        if np.any((q < lo - 1e-6) | (q > hi + 1e-6)):
            logger.warning("IK configuration outside the joint limits: %s", np.round(q, 4))
