"""The robot drawn as hulls (teleop.visuals): fewer faces, the same outline, nothing else changed."""

import mujoco
import numpy as np
import pytest

from teleop import robot as rb
from teleop.env import SimEnv
from teleop.env_config import EnvConfig
from teleop.errors import InvalidConfig, InvalidName


def _visual_meshes(model: mujoco.MjModel, prefix: str) -> list[int]:
    return [
        g
        for g in range(model.ngeom)
        if model.geom_group[g] == 2
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        and model.body(model.geom_bodyid[g]).name.startswith(prefix)
    ]


def _world_box(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    world = model.mesh_vert[start : start + count] @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]
    return np.stack([world.min(0), world.max(0)])


@pytest.fixture(scope="module")
def hand_models():
    return {v: rb.build_robot_spec(hand_visual=v).compile() for v in ("mesh", "hull")}


def test_the_hull_hand_has_a_third_of_the_faces_and_each_link_keeps_its_extent(hand_models):
    mesh, hull = hand_models["mesh"], hand_models["hull"]
    a, b = _visual_meshes(mesh, rb.HAND_PREFIX), _visual_meshes(hull, rb.HAND_PREFIX)
    assert len(a) == len(b) >= 16  # every link still drawn
    faces = [sum(int(m.mesh_facenum[m.geom_dataid[g]]) for g in gs) for m, gs in ((mesh, a), (hull, b))]
    assert faces[1] < 0.4 * faces[0], faces
    qpos = np.zeros(mesh.nq)
    qpos[:7] = rb.ARM_HOME
    qpos[7:] = 0.3  # a bent hand: the hulls ride on their links
    boxes = []
    for m in (mesh, hull):
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        boxes.append({m.body(m.geom_bodyid[g]).name: _world_box(m, d, g) for g in _visual_meshes(m, rb.HAND_PREFIX)})
    assert boxes[0].keys() == boxes[1].keys()
    for body, box in boxes[0].items():  # a hull has the same extreme points as its mesh
        np.testing.assert_allclose(boxes[1][body], box, atol=1e-5, err_msg=body)

    def colours(m: mujoco.MjModel, geoms: list[int]) -> dict[str, tuple]:
        return {m.body(m.geom_bodyid[g]).name: (m.geom_matid[g], tuple(m.geom_rgba[g])) for g in geoms}

    assert colours(mesh, a) == colours(hull, b)  # each link keeps its material and colour


def test_the_hull_hand_leaves_collisions_and_masses_alone(hand_models):
    mesh, hull = hand_models["mesh"], hand_models["hull"]

    def collision(m: mujoco.MjModel) -> list[tuple]:
        return [
            (m.body(m.geom_bodyid[g]).name, int(m.geom_type[g]), *m.geom_size[g], *m.geom_pos[g], *m.geom_quat[g])
            for g in range(m.ngeom)
            if m.geom_contype[g] or m.geom_conaffinity[g]
        ]

    assert len(collision(mesh)) > 20 and collision(mesh) == collision(hull)
    np.testing.assert_allclose(mesh.body_mass, hull.body_mass)  # the hand's mass is its visual meshes'
    np.testing.assert_allclose(mesh.body_inertia, hull.body_inertia)
    np.testing.assert_allclose(mesh.body_ipos, hull.body_ipos)
    assert mesh.body_mass[mesh.body("allegro/palm").id] > 0.3
    arm = rb.build_robot_spec(arm_visual="mesh", hand_visual="mesh").compile()
    np.testing.assert_allclose(arm.body_mass, mesh.body_mass)  # nor does the arm's


def test_a_visual_that_does_not_exist_is_refused_naming_the_valid_ones():
    with pytest.raises(InvalidConfig, match="hand_visual must be one of hull, mesh, got 'wire'"):
        EnvConfig(hand_visual="wire")
    with pytest.raises(InvalidName, match="Available arm visuals: hull, mesh"):
        rb.build_robot_spec(arm_visual="wire")


def test_a_dataset_recorded_before_the_setting_reads_back_as_the_mesh_it_showed():
    from vtdata.dataset.spec import RecordingInfo

    info = RecordingInfo("push", "push it", ("box",), ("index",), env=EnvConfig()).to_dict()
    assert info["env"]["hand_visual"] == "hull"  # today's default, stored
    assert RecordingInfo.from_dict(info).env.hand_visual == "hull"
    del info["env"]["hand_visual"]  # as datasets recorded before 2026-12-21 store it
    assert RecordingInfo.from_dict(info).env.hand_visual == "mesh"


def test_a_recording_keeps_its_tasks_contact_settings_and_one_from_before_them_had_the_panda_models():
    from vtdata.collect.record import recording_spec
    from vtdata.dataset.spec import RecordingInfo

    rack = recording_spec(SimEnv("rack_plate", EnvConfig(render_camera=False, render_tactile=False))).info
    assert rack.contact == {"friction_cone": "elliptic", "impratio": 10.0}
    stored = rack.to_dict()
    assert RecordingInfo.from_dict(stored) == rack
    del stored["contact"]  # as datasets recorded before 2026-12-24 store it
    before = RecordingInfo.from_dict(stored)
    assert before.contact == {"friction_cone": "pyramidal", "impratio": 10.0}
    assert rack.differences(before) == ["contact.friction_cone: 'elliptic' -> 'pyramidal'"]


def test_a_demonstration_runs_bit_for_bit_the_same_with_either_hand_and_touches_the_same():
    """Only what the camera draws changes: joints, objects and every tactile image and wrench agree exactly."""
    from teleop import demos
    from teleop.env import SimEnv

    runs = {}
    for visual in ("mesh", "hull"):
        env = SimEnv("push", EnvConfig(hand_visual=visual, render_camera=False))
        demo = demos.load("push", "success", env.config.ctrl_dt, seed=3)
        frame = env.reset(3)
        demo.reset(frame)
        states, forces, images = [], [], []
        for _ in range(150):
            action = demo.act(frame)
            if action is None:
                break
            frame = env.step(action)
            states.append(np.concatenate([env.data.qpos, env.data.qvel]))
            forces.append(frame.tactile_force)
            images.append(np.stack(list(frame.tactile.values())))
        env.close()
        runs[visual] = np.array(states), np.array(forces), np.array(images)
    (qa, fa, ia), (qb, fb, ib) = runs["mesh"], runs["hull"]
    assert len(qa) == 150 and np.abs(fa).max() > 0.5  # the hand touched something on the way
    np.testing.assert_array_equal(qa, qb)
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(ia, ib)
