"""Real-rig import: a ROS 2 (CDR) MCAP file, generated here, converts through a mapping file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleop.robot import ARM_JOINTS, HAND_JOINTS
from vtdata.dataset import VtDataset, schema
from vtdata.errors import VtdataError
from vtdata.ingest.rawlog import RawLogError
from vtdata.ingest.rig import JOINTS, RigMapping

TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
SEP = "=" * 80 + "\n"
IMAGE = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
    "uint8[] data\n" + SEP + HEADER + SEP + TIME
)
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    + SEP + HEADER + SEP + TIME
)  # fmt: skip
COMPRESSED = "std_msgs/Header header\nstring format\nuint8[] data\n" + SEP + HEADER + SEP + TIME
POSE = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n" + SEP + HEADER + SEP + TIME + SEP
    + "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n" + SEP
    + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
)  # fmt: skip
FINGERS = ("thumb", "index", "middle", "ring")


def _header(t):
    return {"stamp": {"sec": int(t), "nanosec": round((t - int(t)) * 1e9)}, "frame_id": "world"}


def _write_rig(path, seconds=1.0, drop_tactile=False, compressed_scene=False):
    from mcap_ros2.writer import Writer

    rng = np.random.default_rng(0)
    with open(path, "wb") as f:
        w = Writer(f)
        jpeg_s = w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED)
        img_s, js_s, pose_s = (w.register_msgdef(n, d) for n, d in (
            ("sensor_msgs/msg/Image", IMAGE), ("sensor_msgs/msg/JointState", JOINT_STATE),
            ("geometry_msgs/msg/PoseStamped", POSE)))  # fmt: skip

        def image(topic, t, img, enc):
            h, wd = img.shape[:2]
            msg = {"header": _header(t), "height": h, "width": wd, "encoding": enc, "is_bigendian": 0,
                   "step": wd * 3, "data": img.tobytes()}  # fmt: skip
            w.write_message(topic, img_s, msg, log_time=round(t * 1e9), publish_time=round(t * 1e9))

        for k in range(round(seconds * 30) + 1):
            t = k / 30 + 0.002
            scene = np.full((24, 32, 3), k % 255, np.uint8)
            if compressed_scene:
                import cv2

                png = cv2.imencode(".png", scene[..., ::-1])[1].tobytes()
                msg = {"header": _header(t), "format": "png", "data": png}
                w.write_message("/camera/color/image_raw", jpeg_s, msg, log_time=round(t * 1e9))
            else:
                image("/camera/color/image_raw", t, scene, "rgb8")
        for k in range(round(seconds * 60) + 1):
            t = k / 60
            for i, finger in enumerate(FINGERS):
                if drop_tactile and finger == "index" and 0.4 < t < 0.6:
                    continue
                bgr = np.zeros((12, 16, 3), np.uint8)
                bgr[..., 0] = 10 * i  # blue channel in BGR
                image(f"/digit/{finger}/image", t, bgr, "bgr8")
        for k in range(round(seconds * 100) + 1):
            t = k / 100 + rng.normal(0, 0.001)
            arm = {"header": _header(t), "name": [f"panda_{j}" for j in ARM_JOINTS], "position": [0.1 * t] * 7,
                   "velocity": [], "effort": []}  # fmt: skip
            hand = {
                "header": _header(t),
                "name": list(HAND_JOINTS),
                "position": [0.5 * t] * 16,
                "velocity": [],
                "effort": [],
            }
            w.write_message("/franka/joint_states", js_s, arm, log_time=round(max(t, 0) * 1e9))
            w.write_message("/allegro/joint_states", js_s, hand, log_time=round(max(t, 0) * 1e9))
            pose = {"header": _header(t), "pose": {"position": {"x": 0.4 + 0.1 * t, "y": 0.0, "z": 0.3},
                                                   "orientation": {"x": 0.0, "y": 1.0, "z": 0.0, "w": 0.0}}}  # fmt: skip
            w.write_message("/franka/ee_pose", pose_s, pose, log_time=round(max(t, 0) * 1e9))
            cube = {"header": _header(t), "pose": {"position": {"x": 0.5, "y": 0.1, "z": 0.02},
                                                   "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}  # fmt: skip
            w.write_message("/mocap/cube", pose_s, cube, log_time=round(max(t, 0) * 1e9))
        w.finish()
    return path


def _mapping(tmp_path, **extra):
    values = {
        "task": "push", "instruction": "push the cube", "scene": "/camera/color/image_raw",
        "tactile": {f: f"/digit/{f}/image" for f in FINGERS},
        "joints": ["/franka/joint_states", "/allegro/joint_states"],
        "joint_names": {f"panda_{j}": j for j in ARM_JOINTS}, "wrist": "/franka/ee_pose",
        "objects": {"cube": "/mocap/cube"}, "hand_open": [0.0] * 16, "hand_closed": [1.0] * 16, **extra,
    }  # fmt: skip
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(values))
    return path


def test_a_ros2_rig_recording_converts_through_the_mapping(tmp_path, capsys):
    from vtdata.cli import main as cli_main

    rec = _write_rig(tmp_path / "rig.mcap")
    out = tmp_path / "ds"
    assert cli_main(["import-rig", str(rec), "--mapping", str(_mapping(tmp_path)), "--out", str(out)]) == 0
    _ep = VtDataset(out).episode(0)
    table, videos = _ep.columns, _ep.videos
    n = len(table["frame_index"])
    assert n == 30  # 31 camera frames; the last has no next pose for its action
    state = np.asarray(table[schema.STATE_KEY])
    t = 0.002 + np.arange(n) / 30
    np.testing.assert_allclose(state[:, 0], 0.4 + 0.1 * t, atol=2e-3)  # wrist x follows the pose stream
    np.testing.assert_allclose(state[:, 3:7], [[0, 0, 1, 0]] * n, atol=1e-6)  # xyzw (0, 1, 0, 0) -> wxyz
    np.testing.assert_allclose(state[:, 8:15], 0.1 * t[:, None] * np.ones(7), atol=2e-3)  # arm joints by name
    np.testing.assert_allclose(state[:, 7], np.clip(0.5 * t, 0, 1), atol=6e-3)  # hand closure (100 Hz: up to 10 ms old)
    actions = np.asarray(table[schema.ACTION_KEY])
    np.testing.assert_allclose(actions[:-1, :3], np.diff(state[:, :3], axis=0), atol=1e-6)  # motion to the next frame
    assert actions[:, 0].mean() == pytest.approx(0.1 / 30, abs=2e-4)
    np.testing.assert_allclose(actions[:, 3], 1.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(table[schema.ENV_KEY])[0], [0.5, 0.1, 0.02, 1, 0, 0, 0], atol=1e-6)
    index = videos[schema.tactile_key("index")][0]
    assert abs(float(index[..., 2].mean()) - 10) < 3 and float(index[..., 0].mean()) < 3  # BGR -> RGB
    assert len(JOINTS) == 23
    # the index sensor drops out for 0.2 s: those frames are left out, not filled with old images
    gappy = _write_rig(tmp_path / "gap.mcap", drop_tactile=True)
    assert cli_main(["import-rig", str(gappy), "--mapping", str(_mapping(tmp_path)), "--out", str(tmp_path / "g")]) == 0
    _ep = VtDataset(tmp_path / "g").episode(0)
    table, _ = _ep.columns, _ep.videos
    assert 20 < len(table["frame_index"]) < 28
    # a CompressedImage scene topic decodes to the same frames
    png = _write_rig(tmp_path / "png.mcap", compressed_scene=True)
    assert cli_main(["import-rig", str(png), "--mapping", str(_mapping(tmp_path)), "--out", str(tmp_path / "p")]) == 0
    _ep = VtDataset(tmp_path / "p").episode(0)
    _, png_videos = _ep.columns, _ep.videos
    np.testing.assert_array_equal(np.stack(png_videos[schema.SCENE_KEY]), np.stack(videos[schema.SCENE_KEY]))


def test_rig_import_errors_name_the_problem(tmp_path, capsys):
    from vtdata.cli import main as cli_main

    rec = _write_rig(tmp_path / "rig.mcap", seconds=0.5)
    bad = _mapping(tmp_path, joint_names={})  # the arm's rig names are not vtdata's
    assert cli_main(["import-rig", str(rec), "--mapping", str(bad), "--out", str(tmp_path / "a")]) == 2
    assert "joint1" in capsys.readouterr().err
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"task": "push", "scnee": "/x"}))
    with pytest.raises(RawLogError, match=r"unknown key\(s\) \['scnee'\].*missing key\(s\).*Valid keys"):
        RigMapping.load(path)
    nowrist = _mapping(tmp_path, wrist="/franka/pose")
    assert cli_main(["import-rig", str(rec), "--mapping", str(nowrist), "--out", str(tmp_path / "b")]) == 2
    assert "/franka/pose" in capsys.readouterr().err


def test_a_rig_dataset_records_its_source_and_mapping(tmp_path):
    from vtdata.cli import main as cli_main

    rec = _write_rig(tmp_path / "rig.mcap", seconds=0.5)
    out = tmp_path / "ds"
    assert cli_main(["import-rig", str(rec), "--mapping", str(_mapping(tmp_path)), "--out", str(out)]) == 0
    ds = VtDataset(out)
    assert ds.recording.source == "rig" and ds.recording.env is None and ds.task == "push"
    assert ds.recording.rig["wrist"] == "/franka/ee_pose" and ds.objects == ["cube"]
    assert [(r.mode, r.seed) for r in ds.episodes()] == [("rig", 0)]
    with pytest.raises(VtdataError, match="real rig"):
        ds.env_config()
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(RawLogError, match=r"bad\.json: not valid JSON"):
        RigMapping.load(bad)
