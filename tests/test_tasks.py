"""Every registered task: reset and step without NaN; its demonstrator's modes do what they say."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from teleop import demos
from teleop.action import Action
from teleop.demos.milestones import demonstrate
from teleop.env import EnvConfig, SimEnv
from teleop.errors import InvalidConfig
from teleop.tasks import TASKS
from teleop.tasks.rack_plate import RackPlateConfig, RackPlateTask
from vtdata.collect.record import run_episode

MODES = [(task, mode) for task in sorted(TASKS) for mode in demos.modes(task)]
_envs: dict[str, SimEnv] = {}


def _env(task: str) -> SimEnv:
    if task not in _envs:
        _envs[task] = SimEnv(task, EnvConfig(render_camera=False, render_tactile=False))
    return _envs[task]


def _successes(task: str, mode: str, seeds: range) -> list[bool]:
    env = _env(task)
    return [run_episode(env, demos.load(task, mode, env.config.ctrl_dt, seed=s), s, 900, None).success for s in seeds]


@pytest.mark.parametrize("task", sorted(TASKS))
def test_reset_and_step_without_nan(task):
    env = _env(task)
    frame = env.reset(0)
    assert frame.env_state.shape == (len(env.task.environment_names()),)
    assert env.task.instruction and env.task.description
    rng = np.random.default_rng(0)
    for _ in range(20):
        dpos = rng.normal(0, 0.005, 3)
        frame = env.step(Action.from_array([*dpos, 1, 0, 0, 0, rng.uniform()]))
        assert all(
            np.all(np.isfinite(v))
            for v in (frame.wrist_pos, frame.wrist_quat, frame.arm_q, frame.hand_q, frame.env_state)
        )
        assert np.all(np.isfinite(frame.env_state)) and np.all(np.isfinite(frame.tactile_force))
    assert not frame.success  # random motion does not solve a task


@pytest.mark.parametrize(("task", "mode"), MODES)
def test_demonstrator_modes_on_a_few_seeds(task, mode):
    results = _successes(task, mode, range(3))
    if mode == "success":
        assert sum(results) >= 2, results
    else:
        assert sum(results) <= 1, results


@pytest.mark.slow
@pytest.mark.parametrize(("task", "mode"), [(t, m) for t, m in MODES if t != "push"])  # push: test_push.py
def test_demonstrator_modes_over_ten_seeds(task, mode):
    results = _successes(task, mode, range(10))
    if mode == "success":
        assert sum(results) >= 8, results
    else:
        assert sum(results) <= 2, results


def test_every_task_has_a_demonstrator_with_two_failure_modes():
    for task in TASKS:
        assert len(demos.modes(task)) >= 3, task


def test_button_success_latches_after_the_click():
    env = _env("press_button")
    env.reset(0)
    task = env.task
    env.data.qpos[task._joint_adr] = -0.008
    assert task.success(env.model, env.data)
    env.data.qpos[task._joint_adr] = 0.0
    assert task.success(env.model, env.data)
    env.reset(0)
    assert not env.task.success(env.model, env.data)


def test_scribbled_ink_is_seen_by_the_scene_camera():
    env = SimEnv("scribble_marker", EnvConfig(render_tactile=False))
    result = run_episode(env, demos.load("scribble_marker", "success", env.config.ctrl_dt, seed=0), 0, 900, None)
    task = env.task
    assert result.success and task.trace_length >= 0.1
    assert np.sum(np.linalg.norm(task.ink[:, 1] - task.ink[:, 0], axis=1)) == pytest.approx(task.trace_length)
    with_ink = env.camera.render(env.data, task.decorate_scene).astype(np.int16)
    without = env.camera.render(env.data).astype(np.int16)  # the same state, no ink drawn
    changed = np.abs(with_ink - without).sum(axis=2) > 60
    assert changed.sum() >= 25, changed.sum()  # the trace covers a visible patch of pixels
    env.reset(1)
    assert task.trace_length == 0.0 and len(task.ink) == 0  # reset wipes the paper
    env.close()


def test_wrench_only_sensing_matches_the_full_render():
    """Without tactile images the sensors skip their rays; the wrenches are the same."""
    forces = []
    for render in (True, False):
        env = SimEnv("stack_cubes", EnvConfig(render_camera=False, render_tactile=render))
        demo = demos.load("stack_cubes", "success", env.config.ctrl_dt, seed=0)
        frame = env.reset(0)
        demo.reset(frame)
        trace = []
        for _ in range(110):  # through the grasp
            frame = env.step(demo.act(frame))
            trace.append(frame.tactile_force)
        forces.append(np.array(trace))
        assert bool(frame.tactile) == render
    assert np.abs(forces[0]).max() > 1.0  # the pads do press the cube
    np.testing.assert_array_equal(forces[0], forces[1])


@pytest.mark.parametrize("task", ["push", "press_button", "scribble_marker"])
def test_a_restored_snapshot_continues_exactly_as_the_episode_did(task):
    """Physics, controllers, the task's own state and the sensors' noise all come back."""

    env = SimEnv(task, EnvConfig(camera_height=48, camera_width=64))
    demo = demos.load(task, "success", env.config.ctrl_dt, seed=5)
    frame = env.reset(5)
    demo.reset(frame)
    actions, frames, snap = [], [], None
    for k in range(45):
        if k == 15:
            snap = env.snapshot()
        action = demo.act(frame)
        actions.append(action)
        frame = env.step(action)
        frames.append(frame)
    env.restore(snap)
    for k in range(15, 45):
        again = env.step(actions[k])
        ref = frames[k]
        np.testing.assert_array_equal(again.wrist_pos, ref.wrist_pos)
        np.testing.assert_array_equal(again.env_state, ref.env_state)
        np.testing.assert_array_equal(again.tactile_force, ref.tactile_force)
        np.testing.assert_array_equal(again.scene, ref.scene)
        for finger in again.tactile:
            np.testing.assert_array_equal(again.tactile[finger], ref.tactile[finger])
        assert again.success == ref.success and again.index == ref.index
    env.close()


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_planning_episode_names_phases_its_demonstrator_goes_through(name, tmp_path):
    """The start and the subgoals come in the demonstrator's order."""
    from teleop.demos.milestones import demonstrate

    env = SimEnv(name, EnvConfig(render_camera=False, render_tactile=False))
    demo = demonstrate(env, seed=10_001, max_steps=round(40 / env.config.ctrl_dt))
    plan = env.task.planning
    assert [m.phase for m in demo.subgoals] == list(plan.subgoals)
    steps = [demo.start.step] + [m.step for m in demo.subgoals]
    assert steps == sorted(steps) and demo.start.step < demo.subgoals[0].step
    assert demo.phases[-1] == "done" and len(set(demo.phases)) == len(demo.phases)  # each phase once, in order
    # restoring the start reproduces the frame there (observed from the state itself, where a frame after
    # a step was observed one physics step behind it: within a step's motion)
    frame = env.restore(demo.start.state)
    np.testing.assert_allclose(frame.wrist_pos, demo.start.frame.wrist_pos, atol=2e-3)
    np.testing.assert_allclose(frame.env_state, demo.start.frame.env_state, atol=2e-3)
    env.close()


def test_intermediate_subgoals_keep_every_subgoal_within_reach_of_the_previous_one():
    from teleop.demos.milestones import demonstrate

    env = SimEnv("push", EnvConfig(render_camera=False, render_tactile=False))
    max_steps = round(40 / env.config.ctrl_dt)
    named = demonstrate(env, seed=10_001, max_steps=max_steps)
    demo = demonstrate(env, seed=10_001, max_steps=max_steps, every=60)  # 2 s: one CEM horizon at 6 Hz
    steps = [demo.start.step] + [m.step for m in demo.subgoals]
    assert max(b - a for a, b in itertools.pairwise(steps)) <= 60
    assert [m for m in demo.subgoals if "+" not in m.phase] and len(demo.subgoals) > len(named.subgoals)
    assert [m.phase for m in demo.subgoals if "+" not in m.phase] == [m.phase for m in named.subgoals]
    assert [m.step for m in demo.subgoals if "+" not in m.phase] == [m.step for m in named.subgoals]
    env.close()


def test_phase_subgoals_end_every_phase_of_the_demonstrator_up_to_the_last_subgoal():
    """--phase-subgoals: stack_cubes' declared subgoals (lift, retreat) stay where they were, and every phase
    before the last one ends in a subgoal of its own, so none spans a change of the hand's command."""
    from teleop.demos.milestones import demonstrate
    from vtdata.eval.planners import hand_moves, object_tolerances

    env = SimEnv("stack_cubes", EnvConfig(render_camera=False, render_tactile=False))
    max_steps = round(40 / env.config.ctrl_dt)
    named = demonstrate(env, seed=10_001, max_steps=max_steps)
    demo = demonstrate(env, seed=10_001, max_steps=max_steps, phase_ends=True)
    last = demo.phases.index(named.subgoals[-1].phase)
    assert [m.phase for m in demo.subgoals] == demo.phases[: last + 1]  # approach, descend, grasp, lift, ...
    declared = [m for m in demo.subgoals if m.phase in env.task.planning.subgoals]
    assert [(m.phase, m.step) for m in declared] == [(m.phase, m.step) for m in named.subgoals]
    hands = [m.frame.hand_state for m in demo.subgoals]
    grasp = [m.phase for m in demo.subgoals].index("grasp")
    assert hands[grasp - 1] < 0.05 and hands[grasp] > 0.95  # the descent ends open, the grasp closed
    tolerances = object_tolerances(hands, 0.02, 0.01)  # --place-tolerance: the cube set down, before letting go
    assert [m.phase for m, t in zip(demo.subgoals, tolerances, strict=True) if t == 0.01] == ["lower"]
    moves = hand_moves(hands, float(demo.start.frame.hand_state))  # --grasp-spread, --release-spread
    assert [(m.phase, move) for m, move in zip(demo.subgoals, moves, strict=True) if move] == [
        ("grasp", 1),
        ("release", -1),
    ]
    both = demonstrate(env, seed=10_001, max_steps=max_steps, every=30, phase_ends=True)
    steps = [both.start.step] + [m.step for m in both.subgoals]
    assert steps == sorted(set(steps)) and max(b - a for a, b in itertools.pairwise(steps)) <= 30  # no frame twice
    assert [m.phase for m in both.subgoals if "+" not in m.phase] == [m.phase for m in demo.subgoals]
    env.close()


def test_a_batch_rollout_ends_where_stepping_the_env_does():
    """Many candidates from one state, natively: the same final states as SimEnv.step one by one."""
    from teleop import demos
    from teleop.rollout import BatchRollout

    env = SimEnv("push", EnvConfig(render_camera=False, render_tactile=False))
    demo = demos.load("push", "success", env.config.ctrl_dt, seed=2)
    frame = env.reset(2)
    demo.reset(frame)
    for _ in range(50):  # into the episode: the arm moving, the fingers near the object
        frame = env.step(demo.act(frame))
    state = env.snapshot()
    rng = np.random.default_rng(0)
    actions = np.zeros((3, 25, 8))
    actions[..., :3] = rng.normal(0, 0.003, (3, 25, 3))
    actions[..., 3] = 1.0
    actions[..., 3:7] += rng.normal(0, 0.01, (3, 25, 4))
    actions[..., 7] = rng.uniform(0, 1, (3, 25))
    batch = BatchRollout(env, 3)
    final = batch.run(state, actions)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for p in range(3):
        env.restore(state, observe=False)
        for t in range(25):
            env.step(actions[p, t])
        ref = np.empty(mujoco.mj_stateSize(env.model, full))
        mujoco.mj_getState(env.model, env.data, ref, full)
        np.testing.assert_allclose(final[p], ref, rtol=0, atol=1e-7)
    assert not np.allclose(final[0], final[1])
    env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_scene_camera_sees_the_hand_and_every_object_at_reset(task):
    """A latent cost can only rank what the camera shows: at every reset pose the palm (and 10 cm
    above it, where the fingers reach) and each task object project inside the scene image."""
    from teleop.camera import project
    from teleop.scene import SCENE_FOVY

    env = _env(task)
    cfg = env.config
    for seed in range(8):
        frame = env.reset(seed)
        objects = np.asarray(frame.env_state, np.float64).reshape(-1, 7)[:, :3]
        points = np.vstack([frame.wrist_pos, frame.wrist_pos + np.array([0.0, 0.0, 0.10]), objects])
        px = project(points, cfg.camera_pos, cfg.camera_target, SCENE_FOVY, cfg.camera_height, cfg.camera_width)
        inside = (px[:, 0] > 0) & (px[:, 0] < cfg.camera_width) & (px[:, 1] > 0) & (px[:, 1] < cfg.camera_height)
        assert inside.all(), f"{task} seed {seed}: out of view at pixels {px[~inside].round(1).tolist()}"


@pytest.mark.slow
def test_the_stack_demonstrator_sets_the_cube_down_from_the_evaluation_seeds():
    """eval-plan's trials start at seed 10000; the demonstrator is their ceiling (it let go of the cube
    pinched, so it was carried up and tipped, on 2 of these 10 before its release was tuned)."""
    assert sum(_successes("stack_cubes", "success", range(10000, 10010))) >= 9


@pytest.mark.slow
def test_the_rack_demonstrator_holds_the_plate_from_the_evaluation_seeds():
    """The held-out task's demonstrations and eval-plan's goals come from it: pinching the plate's rim at its
    true thickness, it let the plate slide out and drop during the carry on 5 of these 20 (15/20)."""
    assert sum(_successes("rack_plate", "success", range(10000, 10020))) >= 18


def test_a_plate_leaning_on_a_divider_stands_in_its_slot():
    """eval-plan's oracle left plates leaning 15-16 degrees on a divider, resting on the base; the slot
    test looked at the plate's centre, which a lean puts beside the 1 cm of play a slot leaves, so a
    plate standing in its slot failed the predicate. The test now looks at where the plate rests."""
    from teleop.tasks.base import body_axis

    env = _env("rack_plate")
    task, model, data = env.task, env.model, env.data
    cfg = task.config

    def put(lean_deg: float, slot_y: float, lift: float) -> np.ndarray:
        """The plate's bottom at ``slot_y`` (rack frame) ``lift`` above the base, leaning to -y."""
        env.reset(0)
        mujoco.mj_forward(model, data)
        rot, rack = data.xmat[task._rack].reshape(3, 3), data.xpos[task._rack].copy()
        th = np.deg2rad(lean_deg)
        bottom = rack + rot @ np.array([0.0, slot_y, cfg.base_height + lift])
        tilt = rot @ np.array([[1, 0, 0], [0, np.cos(th), -np.sin(th)], [0, np.sin(th), np.cos(th)]])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, tilt.ravel())
        task.set_object_pose(data, 0, bottom + cfg.plate_radius * tilt[:, 2], quat)
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        return rot

    middle = cfg.slot_offsets()[1]
    rot = put(12.0, middle + 0.004, 0.003)
    for _ in range(round(1.5 / model.opt.timestep)):  # let it fall against the divider and settle
        mujoco.mj_step(model, data)
    state = task.environment_state(data)
    lean = np.degrees(np.arcsin(abs(body_axis(state[3:7], 1)[2])))
    centre_y = (rot.T @ (state[:3] - state[7:10]))[1] - middle
    assert 10.0 < lean < 20.0  # it leans on the divider, within the predicate's 20 degrees
    assert abs(centre_y) > (cfg.slot_width - cfg.plate_thickness) / 2 + 0.002  # its centre beside the slot's play
    assert task.slot_of(data) == 1 and task.success(model, data)
    # upright, its bottom on a divider (between two slots) or past the rack's end: in no slot
    put(0.0, middle + cfg.pitch / 2, 0.05)
    assert task.slot_of(data) is None and not task.success(model, data)
    put(0.0, middle, 0.0)
    assert task.slot_of(data) == 1
    plate = task.environment_state(data)[:7].astype(float)
    task.set_object_pose(data, 0, plate[:3] + rot[:, 0] * (cfg.rack_length / 2 + 0.01), plate[3:])
    assert task.slot_of(data) is None  # along its slot, past the rack's end


def _plate_drift_in_the_grip(config: RackPlateConfig, seed: int = 10016) -> float:
    """Largest drift of the plate in the palm's frame [m] while the wrist, from the rack demonstrator's
    carry (the plate pinched by its rim), swings 15 cm sideways at 0.3 m/s and back, three times."""
    env = SimEnv(RackPlateTask(config), EnvConfig(render_camera=False, render_tactile=False))
    env.restore(demonstrate(env, seed, 900).start.state)
    task, data, palm, dt = env.task, env.data, env._palm_site, env.config.ctrl_dt

    def in_palm() -> np.ndarray:
        return data.site_xmat[palm].reshape(3, 3).T @ (data.xpos[task._plate] - data.site_xpos[palm])

    start, worst = in_palm(), 0.0
    for k in range(round(3.0 / dt)):
        side = 1.0 if (k * dt) % 1.0 < 0.5 else -1.0
        env.step(np.array([0.0, side * 0.3 * dt, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        worst = max(worst, float(np.linalg.norm(in_palm() - start)))
    return worst


def test_the_rack_plate_stays_in_its_rim_grip_while_the_wrist_swings():
    """eval-plan's oracle lost the plate from the grip in the carry (slid 4 cm, or fell) under the pyramidal
    cones every task had; rack_plate's elliptic cones hold it about four times as firmly (measured: 0.3 cm
    against 1.2 cm on this seed; under MuJoCo's own impratio of 1 it falls out)."""
    held = _plate_drift_in_the_grip(RackPlateConfig())
    crept = _plate_drift_in_the_grip(RackPlateConfig(friction_cone="pyramidal"))
    dropped = _plate_drift_in_the_grip(RackPlateConfig(friction_cone="pyramidal", impratio=1.0))
    assert held < 0.006, f"the plate moved {100 * held:.1f} cm in the grip"
    assert crept > 2 * held  # the control: the same swing under the cones every other task keeps
    assert dropped > 0.05


def test_task_contact_options_are_validated_and_reach_the_model():
    with pytest.raises(InvalidConfig, match="pyramidal, elliptic"):
        RackPlateConfig(friction_cone="cone")
    with pytest.raises(InvalidConfig, match="impratio"):
        RackPlateConfig(impratio=0.5)
    rack, push = _env("rack_plate").model, _env("push").model
    assert rack.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and rack.opt.impratio == 10.0
    assert push.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and push.opt.impratio == 10.0  # the Menagerie Panda's


def test_a_wipe_counts_only_to_the_left_with_the_cloth_on_the_table():
    """eval-plan found planners 'succeeding' by pushing the cloth off the table (where it fell for ever)
    or to the right; the predicate asks for what the instruction says."""
    env = _env("wipe_cloth")
    env.reset(0)
    task, model, data = env.task, env.model, env.data
    start = task.environment_state(data)[:7].copy()
    half = task.config.half_size[2]

    def placed(dx: float, dy: float, z: float) -> bool:
        task.set_object_pose(data, 0, start[:3] + np.array([dx, dy, z - start[2]]), start[3:7])
        mujoco.mj_forward(model, data)
        return task.success(model, data)

    assert placed(0.0, 0.10, half)  # wiped 10 cm to the left, lying on the table
    assert not placed(0.0, 0.05, half)  # not far enough
    assert not placed(0.0, -0.10, half)  # to the right
    assert not placed(0.0, 0.10, -0.3)  # off the table, falling
    task.set_object_pose(data, 0, np.array([1.2, 0.0, 0.05]), start[3:7])  # beyond the table's far edge
    for _ in range(round(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert -0.8 < task.environment_state(data)[2] < -0.7  # landed on the floor, not falling for ever


def test_a_cube_stacked_on_any_of_its_faces_is_stacked_and_one_on_an_edge_is_not():
    """stack_cubes' predicate: the blue cube set on the yellow one counts whichever face it rests on (a cube
    that fell onto a side and was stacked so), not leaning 45 degrees; the test once asked its z axis up."""
    env = SimEnv("stack_cubes", EnvConfig(render_camera=False, render_tactile=False))
    env.reset(10_001)
    task, model, data = env.task, env.model, env.data
    yellow = task.environment_state(data)[7:10].astype(float)
    on_top = yellow + np.array([0.0, 0.0, task.config.yellow_half + task.config.blue_half])

    def stacked(quat: np.ndarray) -> bool:
        task.set_object_pose(data, 0, on_top, quat)  # the hand stays where the reset put it, far from both
        mujoco.mj_forward(model, data)
        return task.success(model, data)

    half = np.sqrt(0.5)
    assert stacked(np.array([1.0, 0.0, 0.0, 0.0]))  # on its bottom face
    assert stacked(np.array([half, half, 0.0, 0.0]))  # fallen onto a side: turned 90 degrees about x
    assert stacked(np.array([half, 0.0, half, 0.0]))  # about y
    tilt = np.pi / 8  # 45 degrees about x: on an edge
    assert not stacked(np.array([np.cos(tilt), np.sin(tilt), 0.0, 0.0]))
    env.close()
