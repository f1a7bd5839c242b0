import mujoco
import numpy as np

from teleop import robot as rb
from teleop.scene import SCENE_CAMERA


def test_model_has_expected_actuators_cameras_and_sensors(push_env):
    m = push_env.model
    names = [m.actuator(i).name for i in range(m.nu)]
    assert names[:7] == [f"actuator{i}" for i in range(1, 8)]
    assert len(names) == 7 + 16
    assert all(n.startswith("allegro/") for n in names[7:])
    assert m.camera(SCENE_CAMERA).id >= 0
    for tip in rb.fingertips():
        site = m.site(tip.site)
        assert m.body(int(m.site_bodyid[site.id])).name == tip.body
    assert m.site(rb.PALM_SITE).id >= 0
    assert m.opt.timestep == 0.002
    assert m.vis.quality.offsamples == 0


def test_scene_image_shape_and_not_blank(push_env):
    frame = push_env.reset(0)
    assert frame.scene.shape == (192, 320, 3) and frame.scene.dtype == np.uint8
    assert frame.scene.std() > 10  # a rendered scene, not a constant image


def test_tactile_site_z_points_out_of_the_pad(push_env):
    """Flexing a finger moves its tip along the pad normal (the site's +z)."""
    m = push_env.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    site = m.site("allegro/tactile_index").id
    before = d.site_xpos[site].copy()
    normal = d.site_xmat[site].reshape(3, 3)[:, 2].copy()
    d.qpos[m.jnt_qposadr[m.joint("allegro/ffj3").id]] += 0.2
    mujoco.mj_forward(m, d)
    moved = d.site_xpos[site] - before
    assert np.dot(moved / np.linalg.norm(moved), normal) > 0.9


def test_ik_model_palm_site_matches_full_model():
    full = rb.build_robot_spec().compile()
    ik = rb.build_ik_spec().compile()
    df, di = mujoco.MjData(full), mujoco.MjData(ik)
    q = rb.ARM_HOME + np.array([0.1, -0.2, 0.1, 0.3, -0.1, 0.2, 0.4])
    df.qpos[:7] = q
    di.qpos[:7] = q
    mujoco.mj_kinematics(full, df)
    mujoco.mj_kinematics(ik, di)
    np.testing.assert_allclose(df.site(rb.PALM_SITE).xpos, di.site(rb.PALM_SITE).xpos, atol=1e-9)
    np.testing.assert_allclose(df.site(rb.PALM_SITE).xmat, di.site(rb.PALM_SITE).xmat, atol=1e-9)
