"""Many action sequences run from one simulation state at once, as :meth:`SimEnv.step` would run each.

A planner that uses the simulator itself as its model (the oracle of ``vtdata eval-plan``) scores
dozens of candidate sequences per CEM iteration. Stepping a :class:`~teleop.env.SimEnv` per candidate
renders, senses and solves the IK one candidate at a time; here the wrist IK is solved for all
candidates in lockstep (:class:`BatchIK`: the same QP as :class:`teleop.ik.LeanSolve`, its assembly
batched), the hand controller is replayed in numpy, and the physics runs natively
(``mujoco.rollout``, optionally on several threads) from the same state with the same controls and
the same number of physics steps per control step. Only final states come back; nothing is rendered
or sensed unless asked for (:meth:`BatchRollout.load`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleop.env import SimEnv, SimState
from teleop.names import PALM_SITE


class BatchIK:
    """The wrist controller's IK for ``size`` candidates in lockstep.

    Args:
        env: Supplies the IK model, tasks, limits and settings.
        size: Candidates solved together.
    """

    def __init__(self, env: SimEnv, size: int) -> None:
        import daqp
        from mink.lie import _lie_ops_c as native

        lean = env.wrist._lean
        self._daqp, self._native = daqp, native
        self.model, self.lean, self.size = lean.model, lean, size
        self.data = [mujoco.MjData(self.model) for _ in range(size)]
        self.site = self.model.site(PALM_SITE).id
        nv = self.model.nv
        self.jac = np.empty((size, 6, nv))
        self._jp, self._jr = np.empty((3, nv)), np.empty((3, nv))
        self.qpos = np.empty((size, self.model.nq))

    def reset(self, q: np.ndarray) -> None:
        """Every candidate's IK configuration to ``q`` [rad]."""
        for d in self.data:
            d.qpos[:] = q
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)

    def solve(self, targets: np.ndarray, dt: float, iterations: int, posture: np.ndarray) -> np.ndarray:
        """Advance every candidate towards its wrist target ``(P, 7)`` (wxyz_xyz) over ``dt`` [s] in
        ``iterations`` sub-steps; returns the joint solutions ``(P, nq)`` [rad]."""
        native, m, lean = self._native, self.model, self.lean
        ft, pt, pos, vel = lean.frame, lean.posture, lean.joint_limit, lean.speed_limit
        sub_dt = dt / iterations
        nv = m.nv
        eye_cost = pt.cost[:, None] * np.eye(nv)  # (nv, nv): the posture task's weighted Jacobian
        p_gain = -pt.gain * pt.cost
        errors, jacobians = np.empty((self.size, 6)), np.empty((self.size, 6, nv))
        perr, dmax, dmin = np.empty((self.size, nv)), np.empty((self.size, nv)), np.empty((self.size, nv))
        for _ in range(iterations):
            for p, d in enumerate(self.data):
                xmat, xpos = d.site_xmat[self.site], d.site_xpos[self.site]
                frame = native.xmat_xpos_to_wxyz_xyz(xmat, xpos)
                mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
                self.jac[p, :3], self.jac[p, 3:] = self._jp, self._jr
                jac = native.se3_rotation_adjoint_from_xmat(xmat) @ self.jac[p]
                errors[p] = native.se3_rminus(targets[p], frame)
                jacobians[p] = -native.se3_jlog(native.se3_inverse_multiply(targets[p], frame)) @ jac
                mujoco.mj_differentiatePos(m, perr[p], 1.0, posture, d.qpos)
                mujoco.mj_differentiatePos(m, dmax[p], 1.0, d.qpos, pos.upper)
                mujoco.mj_differentiatePos(m, dmin[p], 1.0, pos.lower, d.qpos)
            w_err = ft.cost * (-ft.gain * errors)  # (P, 6)
            w_jac = ft.cost[None, :, None] * jacobians  # (P, 6, nv)
            p_err = p_gain * perr  # (P, nv)
            mu = ft.lm_damping * np.einsum("pi,pi->p", w_err, w_err) + pt.lm_damping * np.einsum(
                "pi,pi->p", p_err, p_err
            )
            weights = np.concatenate([w_jac, np.broadcast_to(eye_cost, (self.size, nv, nv))], axis=1)  # (P, 6+nv, nv)
            hessian = np.einsum("pki,pkj->pij", weights, weights)
            c = -np.einsum("pk,pki->pi", np.concatenate([w_err, p_err], axis=1), weights)
            hessian[:, np.arange(nv), np.arange(nv)] += (lean.damping + mu)[:, None]
            h = np.concatenate(
                [
                    pos.gain * dmax[:, pos.indices],
                    pos.gain * dmin[:, pos.indices],
                    np.broadcast_to(sub_dt * vel.limit, (self.size, len(vel.limit))),
                    np.broadcast_to(sub_dt * vel.limit, (self.size, len(vel.limit))),
                ],
                axis=1,
            )
            for p, d in enumerate(self.data):
                x, _, exitflag, _ = self._daqp.solve(
                    np.ascontiguousarray(hessian[p]), np.ascontiguousarray(c[p]), lean.G, np.ascontiguousarray(h[p]),
                    lean.blower, lean.sense, primal_start=None,
                )  # fmt: skip
                if exitflag <= 0:
                    x = np.zeros(nv)  # (mink would raise; the candidate just stops moving)
                mujoco.mj_integratePos(m, d.qpos, x / sub_dt, sub_dt)
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
        for p, d in enumerate(self.data):
            self.qpos[p] = d.qpos
        return self.qpos.copy()


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of wxyz quaternions ``(P, 4)``."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=1,
    )


class BatchRollout:
    """Runs ``(P, T, 8)`` action sequences from one :class:`~teleop.env.SimState`, each exactly as ``T``
    calls of :meth:`SimEnv.step` would (controller, physics step count, physics); returns final states.

    Args:
        env: The environment to mirror (its model, controllers and settings; its data is used to
            compute and load results).
        size: Candidates per call.
        threads: Physics threads (``mujoco.rollout``).
    """

    def __init__(self, env: SimEnv, size: int, threads: int = 1) -> None:
        self.env, self.size, self.threads = env, size, threads
        self.ik = BatchIK(env, size)
        self.physics = [mujoco.MjData(env.model) for _ in range(max(1, threads))]
        self._full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.final: np.ndarray | None = None

    def controls(self, state: SimState, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per candidate and physics step, the actuator targets ``(P, N, nu)`` (the arm's and hand's from
        the controllers, the others as in ``env.data`` now); and the physics steps of each control step ``(T,)``."""
        env, cfg = self.env, self.env.config
        p_count, steps = actions.shape[:2]
        dquat = actions[..., 3:7] / np.linalg.norm(actions[..., 3:7], axis=-1, keepdims=True)
        command = np.clip(actions[..., 7], 0.0, 1.0)
        low, high = env.wrist._low, env.wrist._high
        pos = np.broadcast_to(state.wrist_target[0], (p_count, 3)).copy()
        quat = np.broadcast_to(state.wrist_target[1], (p_count, 4)).copy()
        hand = np.full(p_count, state.hand_state)
        self.ik.reset(state.arm_q)
        k0 = state.step_index
        bounds = [round((k0 + t) * cfg.ctrl_dt / cfg.sim_dt) for t in range(steps + 1)]
        per_step = np.diff(bounds)
        ctrl = np.broadcast_to(env.data.ctrl, (p_count, int(per_step.sum()), env.model.nu)).copy()
        max_change = cfg.ctrl_dt / env.hand.close_time
        start = 0
        for t in range(steps):
            pos = np.clip(pos + actions[:, t, :3], low, high)
            quat = _quat_mul(dquat[:, t], quat)
            quat /= np.linalg.norm(quat, axis=1, keepdims=True)
            q_arm = self.ik.solve(np.concatenate([quat, pos], axis=1), cfg.ctrl_dt, cfg.ik.iterations, state.posture)
            hand = hand + np.clip(command[:, t] - hand, -max_change, max_change)
            targets = np.stack([_hand_targets(env, h) for h in hand])  # (P, 16)
            end = start + int(per_step[t])
            ctrl[:, start:end, env._arm_act] = q_arm[:, None, :]
            ctrl[:, start:end, env._hand_act] = targets[:, None, :]
            start = end
        return ctrl, per_step

    def run(self, state: SimState, actions: np.ndarray) -> np.ndarray:
        """Final full-physics states ``(P, nstate)`` of the candidates (also kept for :meth:`load`)."""
        from mujoco import rollout

        env = self.env
        mujoco.mj_setState(env.model, env.data, state.physics, mujoco.mjtState.mjSTATE_INTEGRATION)
        ctrl, _ = self.controls(state, actions)
        initial = np.empty(mujoco.mj_stateSize(env.model, self._full))
        mujoco.mj_getState(env.model, env.data, initial, self._full)
        warm = env.data.qacc_warmstart.copy()
        states, _ = rollout.rollout(
            env.model, self.physics, initial[None], ctrl, initial_warmstart=warm[None], control_spec=mujoco.mjtState.mjSTATE_CTRL
        )  # fmt: skip
        self.final = states[:, -1]
        return self.final

    def load(self, p: int) -> None:
        """Put candidate ``p``'s final state into the environment's data (for rendering, reading poses)."""
        assert self.final is not None, "run() first"
        env = self.env
        mujoco.mj_setState(env.model, env.data, self.final[p], self._full)
        mujoco.mj_forward(env.model, env.data)


def _hand_targets(env: SimEnv, state: float) -> np.ndarray:
    hand = env.hand
    s = np.clip(state / hand.span, 0.0, 1.0)
    eased = s * s * (3.0 - 2.0 * s)
    return hand.open + eased * (hand.closed - hand.open)
