"""The Franka Panda arm with a Wonik Allegro right hand at its flange, built with ``mujoco.MjSpec``.

Models come from MuJoCo Menagerie through the ``mujoco_menagerie`` package (which honours the
``MENAGERIE_ROOT`` environment variable), or from a Menagerie-shaped folder the caller names.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from teleop.errors import ModelNotFound
from teleop.names import ARM_JOINTS, FINGER_CODES, FINGERS, HAND_JOINTS, HAND_PREFIX, PALM_SITE
from teleop.visuals import arm_hulls_as_visuals, check_visual, hand_hulls_as_visuals

__all__ = ["ARM_JOINTS", "FINGERS", "HAND_JOINTS", "HAND_PREFIX", "PALM_SITE", "Fingertip", "build_robot_spec"]

logger = logging.getLogger(__name__)

ARM_HOME = np.array([0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853])
# Distance from the flange to the palm body, as Menagerie's attach example places it [m].
PALM_OFFSET = 0.095
# Where the palm site sits in the palm body frame: on the palm's front face, at its centre [m].
PALM_SITE_POS = (0.03, 0.0, 0.05)
HAND_KP = 10.0  # Allegro position gain [N m / rad]; the 2023 Menagerie file ships kp=1.
HAND_DAMPING = 1.0  # Allegro joint damping [N m s / rad].


@dataclass(frozen=True)
class Fingertip:
    """Geometry of one fingertip's tactile pad, in the fingertip body's frame.

    Attributes:
        finger: Finger name (thumb, index, middle, ring).
        body: Fingertip body name in the compiled model.
        site: Name of the tactile sensor site (origin on the capsule axis; z out of the pad).
        radius: Capsule radius of the fingertip [m].
        half_length: Half-length of the capsule's cylindrical part [m].
    """

    finger: str
    body: str
    site: str
    radius: float
    half_length: float


def fingertips() -> tuple[Fingertip, ...]:
    """The four tactile fingertips, in the order of :data:`FINGERS`."""
    tips = []
    for finger in FINGERS:
        code = FINGER_CODES[finger]
        half = 0.008 if finger == "thumb" else 0.01
        tips.append(
            Fingertip(
                finger=finger,
                body=f"{HAND_PREFIX}{code}_tip",
                site=f"{HAND_PREFIX}tactile_{finger}",
                radius=0.012,
                half_length=half,
            )
        )
    return tuple(tips)


def _load_spec(robot: str, entry: str, root: Path | None) -> mujoco.MjSpec:
    if root is not None:
        path = Path(root) / robot / f"{entry}.xml"
        if not path.is_file():
            raise ModelNotFound(f"{path} does not exist: --menagerie must name a folder laid out like MuJoCo Menagerie")
        return mujoco.MjSpec.from_file(str(path))
    try:
        import mujoco_menagerie as mm

        return mm.get(robot).spec(entry)
    except Exception as exc:  # the package raises several error types (download, registry, ...)
        hint = os.environ.get("MENAGERIE_ROOT", "<unset>")
        raise ModelNotFound(
            f"Could not load Menagerie model {robot}/{entry} through mujoco_menagerie "
            f"(MENAGERIE_ROOT={hint}): {exc}. Offline, set MENAGERIE_ROOT to a Menagerie checkout."
        ) from exc


def build_robot_spec(
    menagerie_root: Path | None = None, arm_visual: str = "hull", hand_visual: str = "hull"
) -> mujoco.MjSpec:
    """Panda (no gripper) + Allegro right hand, with a palm site and four tactile sites.

    Args:
        menagerie_root: Optional folder laid out like MuJoCo Menagerie; ``None`` uses ``mujoco_menagerie``.
        arm_visual: ``"mesh"`` renders the Panda's detailed visual meshes (~130k faces, ~30 ms a
            320x192 frame on a CPU renderer); ``"hull"`` renders its convex collision hulls
            (~2k faces, ~3 ms), which is what recording uses by default.
        hand_visual: ``"mesh"`` renders the Allegro's visual meshes (~25k faces), ``"hull"`` each
            one's convex hull (~7k faces; the default), see :mod:`teleop.visuals`.

    Returns:
        An uncompiled spec; the caller adds the scene and compiles.
    """
    check_visual("arm visual", arm_visual)
    check_visual("hand visual", hand_visual)
    arm = _load_spec("franka_emika_panda", "panda_nohand", menagerie_root)
    if arm_visual == "hull":
        arm_hulls_as_visuals(arm)
    hand = _load_spec("wonik_allegro", "right_hand", menagerie_root)
    if hand_visual == "hull":
        hand_hulls_as_visuals(hand)
    hand.option.cone = arm.option.cone  # avoid the harmless attach conflict warning
    hand.body("palm").pos[:] = (0.0, 0.0, PALM_OFFSET)
    for actuator in hand.actuators:
        actuator.gainprm[0] = HAND_KP
        actuator.biasprm[1] = -HAND_KP
    for joint in hand.joints:
        joint.damping[0] = HAND_DAMPING
    palm = hand.body("palm")
    palm.add_site(name="palm_site", pos=PALM_SITE_POS, size=[0.005, 0, 0], group=4)
    for tip in fingertips():
        body = hand.body(tip.body.removeprefix(HAND_PREFIX))
        z = 0.035 if tip.finger == "thumb" else 0.019
        # Site frame: x along the finger, z out of the pad (the flexion side, +x of the tip body).
        body.add_site(
            name=tip.site.removeprefix(HAND_PREFIX),
            pos=[0.0, 0.0, z],
            quat=_quat_from_matrix(np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])),
            size=[0.003, 0, 0],
            group=4,
        )
    arm.attach(hand, prefix=HAND_PREFIX, site=arm.site("attachment_site"))
    for body in arm.bodies:
        if body.name != "world":
            body.gravcomp = 1.0  # the real arm and hand run with gravity compensation
    return arm


def build_ik_spec(menagerie_root: Path | None = None) -> mujoco.MjSpec:
    """The arm alone with the palm site rigidly placed where the hand puts it (7 DoF IK model)."""
    full = build_robot_spec(menagerie_root, hand_visual="mesh").compile()  # poses only: no hulls needed
    data = mujoco.MjData(full)
    mujoco.mj_kinematics(full, data)
    flange = full.site("attachment_site").id
    palm = full.site(PALM_SITE).id
    rot_f = data.site_xmat[flange].reshape(3, 3)
    pos = rot_f.T @ (data.site_xpos[palm] - data.site_xpos[flange])
    rot = rot_f.T @ data.site_xmat[palm].reshape(3, 3)
    arm = _load_spec("franka_emika_panda", "panda_nohand", menagerie_root)
    arm.body("attachment").add_site(name=PALM_SITE, pos=pos, quat=_quat_from_matrix(rot))
    return arm


def _quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=np.float64).ravel())
    return quat
