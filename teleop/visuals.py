"""How the scene camera shows the robot: its detailed visual meshes, or convex hulls (fast).

A CPU renderer (Mesa's llvmpipe, what offscreen recording runs on) spends its time on the robot's
triangles: the Panda's visual meshes have ~130k faces, the Allegro hand's ~25k, while the rest of a
task's scene has a few thousand. Hulls keep each link's outline and colour at a fraction of the faces:
the arm's are its own collision hulls, the hand's are computed by MuJoCo from each visual mesh's
vertices (a mesh given without faces compiles to the convex hull of its vertices). Only what the camera
draws changes: collision geoms, inertia and the tactile sensors (which cast rays at collision
geometry) are the same either way.
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleop.env_config import VISUALS
from teleop.errors import InvalidConfig, InvalidName

__all__ = ["VISUALS", "arm_hulls_as_visuals", "check_visual", "hand_hulls_as_visuals"]

VISUAL_GROUP = 2  # Menagerie's group of visual geoms
KEPT_GROUP = 5  # the hand's detailed meshes, kept for their mass: not drawn (groups 0-2), not hit (0, 1, 3)


def check_visual(what: str, visual: str) -> None:
    """Raise :class:`InvalidName` unless ``visual`` is one of :data:`VISUALS`."""
    if visual not in VISUALS:
        raise InvalidName(what, visual, VISUALS)


def arm_hulls_as_visuals(arm: mujoco.MjSpec) -> None:
    """Replace the arm's visual meshes with copies of its collision hulls (visual only)."""
    visuals = [g for g in arm.geoms if g.group == VISUAL_GROUP]
    hulls = [g for g in arm.geoms if g.group == 3 and g.type == mujoco.mjtGeom.mjGEOM_MESH]
    for geom in visuals:
        arm.delete(geom)
    arm.add_material(name="hull_white", rgba=[0.92, 0.92, 0.92, 1.0], specular=0.3)
    arm.add_material(name="hull_dark", rgba=[0.25, 0.25, 0.27, 1.0], specular=0.3)
    for geom in hulls:
        body = geom.parent
        dark = body.name in ("link7",)
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=geom.meshname,
            pos=geom.pos,
            quat=geom.quat,
            contype=0,
            conaffinity=0,
            group=VISUAL_GROUP,
            density=0,
            material="hull_dark" if dark else "hull_white",
        )


def hand_hulls_as_visuals(hand: mujoco.MjSpec) -> int:
    """Draw each visual mesh of ``hand`` as the convex hull of its vertices (same body, pose and
    material); returns how many geoms changed.

    The Allegro's links take their mass from their visual meshes (density 800; its collision boxes
    weigh nothing), so each original geom stays where it is, moved to :data:`KEPT_GROUP` (never drawn,
    never hit by a ray) to keep the dynamics exactly, and its hull is added as a massless visual. The
    spec is compiled once on its own to read each mesh's vertices where MuJoCo placed them (in the frame
    of the compiled geom, whose pose the hull takes)."""
    model = hand.compile()
    geoms = [g for g in hand.geoms if g.group == VISUAL_GROUP and g.type == mujoco.mjtGeom.mjGEOM_MESH]
    for k, geom in enumerate(geoms):
        body, mesh = model.body(geom.parent.name).id, model.mesh(geom.meshname).id
        ids = [
            i
            for i in range(model.ngeom)
            if model.geom_bodyid[i] == body and model.geom_group[i] == VISUAL_GROUP and model.geom_dataid[i] == mesh
        ]
        if len(ids) != 1:  # two visual geoms of one mesh on one body: which is which is not known
            raise InvalidConfig(
                f"hand body {geom.parent.name!r} shows mesh {geom.meshname!r} {len(ids)} times; "
                "hand_visual='hull' needs one visual geom per mesh and body (use hand_visual='mesh')"
            )
        gid = ids[0]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        vertices = np.asarray(model.mesh_vert[start : start + count], dtype=np.float64)
        name = f"{geom.meshname}_hull_{k}"
        hand.add_mesh(name=name, uservert=vertices.ravel().tolist())  # no faces: MuJoCo makes the hull
        geom.parent.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=name,
            pos=model.geom_pos[gid].copy(),
            quat=model.geom_quat[gid].copy(),
            contype=0,
            conaffinity=0,
            group=VISUAL_GROUP,
            density=0,
            material=geom.material,
            rgba=geom.rgba,
        )
        geom.group = KEPT_GROUP
    return len(geoms)
