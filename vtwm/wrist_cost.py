"""A proprioceptive goal term: how far a plan's commanded wrist pose ends from the goal frame's wrist pose.

The latent cost reads the wrist only through the image, and on push its search stalls where the arm has
half-turned, 70-100 degrees from the subgoal's wrist (docs/study-log.md, third and fifth sessions). A robot
knows its own wrist pose, and a goal frame taken from a demonstration comes with the wrist pose it was
recorded at. The plan's own actions say where they command the wrist (each one a world-frame translation
and rotation of the IK target), so this term needs no model: the same for every planner, learned or not.
It is added to a planner's cost with a weight (``vtdata eval-plan --wrist-weight``); 0, the paper's way,
leaves the latent cost alone.

The error is in reach units: the distance over :data:`POSITION_UNIT` plus the rotation angle over
:data:`ROTATION_UNIT`, so 1 is a wrist 3 cm off (where a subgoal counts as reached) or turned 30 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from vtwm.cem import ActionScale, CEMError, rotvec_to_quat

POSITION_UNIT = 0.03  # [m]
ROTATION_UNIT = math.pi / 6  # [rad]


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a b`` of quaternions ``(..., 4)`` (w, x, y, z)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def commanded_pose(
    plan: torch.Tensor, scale: ActionScale, start_pos: np.ndarray, start_quat: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where plans ``(P, H, 7)`` (plan units) command the wrist at their end, from the pose now.

    Each 6 Hz step's 30 Hz actions move the IK target by the step's translation and rotation (world frame,
    spread evenly over the chunk: the same as one move by the whole step, see :meth:`ActionScale.to_chunks`).

    Args:
        plan: Candidate plans ``(P, H, 7)``.
        scale: Plan units -> dataset actions.
        start_pos: The wrist's position now [m] ``(3,)``.
        start_quat: The wrist's orientation now (w, x, y, z) ``(4,)``.

    Returns:
        Positions ``(P, 3)`` [m] and unit quaternions ``(P, 4)`` (w, x, y, z).
    """
    if plan.ndim != 3 or plan.shape[-1] < 6:
        raise CEMError(f"plans must be (P, H, 7) in plan units, got {tuple(plan.shape)}")
    plan = plan.detach().float()
    moves = plan[..., :3] * torch.as_tensor(scale.translation, dtype=torch.float32)  # (P, H, 3) [m] per step
    pos = torch.as_tensor(np.asarray(start_pos, np.float32)) + moves.sum(1)  # (P, 3)
    step_rotvec = plan[..., 3:6] * torch.as_tensor(scale.rotation, dtype=torch.float32)  # (P, H, 3) [rad]
    steps = rotvec_to_quat(step_rotvec)  # (P, H, 4): a chunk's rotations about one axis add up to the step's
    quat = torch.as_tensor(np.asarray(start_quat, np.float32)).expand(plan.shape[0], 4)
    for h in range(plan.shape[1]):
        quat = quat_multiply(steps[:, h], quat)  # world frame: the new rotation on the left
    return pos, quat / quat.norm(dim=-1, keepdim=True)


def pose_error(
    pos: torch.Tensor, quat: torch.Tensor, goal_pos: np.ndarray, goal_quat: np.ndarray,
    rotation_unit: float = ROTATION_UNIT,
) -> torch.Tensor:  # fmt: skip
    """Wrist pose error ``(P,)`` in reach units: distance / :data:`POSITION_UNIT` + angle / ``rotation_unit``
    (the angle [rad] that weighs as much as 3 cm; :data:`ROTATION_UNIT` by default)."""
    gp = torch.as_tensor(np.asarray(goal_pos, np.float32))
    gq = torch.as_tensor(np.asarray(goal_quat, np.float32))
    gq = gq / gq.norm()
    distance = (pos - gp).norm(dim=-1)  # (P,)
    angle = 2 * torch.acos((quat * gq).sum(-1).abs().clamp(max=1.0))  # (P,) [rad], either sign of q
    return distance / POSITION_UNIT + angle / rotation_unit


def with_wrist_term(
    cost: Callable[[torch.Tensor], torch.Tensor],
    scale: ActionScale,
    weight: float,
    start: tuple[np.ndarray, np.ndarray],
    goal: tuple[np.ndarray, np.ndarray],
    rotation_unit: float = ROTATION_UNIT,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """``cost(plan) + weight * pose_error(commanded end pose, goal pose)``.

    Args:
        cost: A planner's batched cost, ``(P, H, 7)`` -> ``(P,)``.
        scale: Plan units -> dataset actions.
        weight: Weight of the wrist term (> 0).
        start: The wrist's position [m] and orientation (w, x, y, z) now.
        goal: The goal frame's wrist position [m] and orientation (w, x, y, z).
        rotation_unit: The wrist angle that counts as much as 3 cm [rad] (> 0).
    """
    if not weight > 0:
        raise CEMError(f"the wrist weight must be > 0, got {weight}")
    if not rotation_unit > 0:
        raise CEMError(f"the wrist term's rotation unit must be > 0 [rad], got {rotation_unit}")

    def total(plan: torch.Tensor) -> torch.Tensor:
        pos, quat = commanded_pose(plan, scale, *start)
        return cost(plan) + weight * pose_error(pos, quat, *goal, rotation_unit).to(torch.float32)

    return total
