"""Physical properties of the simulated tactile sensor (dome optics, Winkler gel), on a one-fingertip bench."""

import numpy as np
import pytest

from teleop.tactile import TactileConfig
from teleop.tactile.indenter import INDENTERS, IndenterBench
from teleop.tactile.moments import imprint_stats

QUIET = TactileConfig(noise_std=0.0)


@pytest.fixture(scope="module")
def benches():  # a 12 mm sphere, as large as the other indenters, for the shape comparisons
    return {shape: IndenterBench(shape, QUIET, sphere_radius=0.006) for shape in INDENTERS}


@pytest.mark.parametrize("shape", INDENTERS)
def test_no_contact_image_is_exactly_the_background(benches, shape):
    result = benches[shape].press(0.0)
    np.testing.assert_array_equal(result.image, benches[shape].sensor.background)
    assert np.all(result.wrench == 0)


def test_noise_model_without_contact():
    bench = IndenterBench("sphere", TactileConfig(noise_std=2.0), seed=3)
    diff = bench.press(0.0).image.astype(float) - bench.sensor.background
    assert abs(diff.mean()) < 0.1 and 1.5 < diff.std() < 2.5


@pytest.mark.parametrize("shape", INDENTERS)
def test_imprint_area_and_intensity_grow_with_force(benches, shape):
    bench = benches[shape]
    forces = [0.5, 1.0, 2.0, 4.0]
    areas, intensities, normals = [], [], []
    for force in forces:
        result = bench.press(force, x=0.004)
        areas.append(imprint_stats(result.indentation).area)
        intensities.append(np.abs(result.image.astype(int) - bench.sensor.background).sum())
        normals.append(result.wrench[0])
    assert np.all(np.diff(areas) > 0), areas
    assert np.all(np.diff(intensities) > 0), intensities
    np.testing.assert_allclose(normals, forces, rtol=0.05)


def test_moving_the_contact_moves_the_centroid_the_same_way(benches):
    bench = benches["sphere"]
    xs = np.array([0.0, 0.002, 0.004, 0.006, 0.008])
    rows = np.array([imprint_stats(bench.press(1.5, x=x).indentation).centroid[0] for x in xs])
    assert np.all(np.diff(rows) > 0), rows  # toward the tip -> down the image
    slope, intercept = np.polyfit(xs, rows, 1)
    assert np.max(np.abs(rows - (slope * xs + intercept))) < 0.1 * (rows[-1] - rows[0])  # roughly linear
    ys = np.array([-0.005, -0.0025, 0.0, 0.0025, 0.005])
    cols = np.array([imprint_stats(bench.press(1.5, x=0.004, y=y).indentation).centroid[1] for y in ys])
    assert np.all(np.diff(cols) > 0), cols
    slope, intercept = np.polyfit(ys, cols, 1)
    assert np.max(np.abs(cols - (slope * ys + intercept))) < 0.1 * (cols[-1] - cols[0])


def test_flat_edge_and_corner_are_distinguishable(benches):
    stats = {s: imprint_stats(benches[s].press(1.0, x=0.004).indentation) for s in INDENTERS}
    # an edge across the finger: elongated across (major axis along the columns)
    assert stats["edge"].elongation > 1.5
    assert abs(stats["edge"].orientation - np.pi / 2) < 0.3
    # a flat face on the curved pad: a band along the finger (major axis along the rows)
    assert stats["flat"].elongation > 1.5
    assert min(stats["flat"].orientation, np.pi - stats["flat"].orientation) < 0.3
    # sphere and corner: compact; at a moderate force the corner's point concentrates the pressure
    assert stats["sphere"].elongation < 1.3 and stats["corner"].elongation < 1.3
    sphere, corner = stats["sphere"], stats["corner"]
    assert corner.area < sphere.area and corner.depth > 1.2 * sphere.depth
    assert stats["flat"].area > stats["sphere"].area


def test_shear_shifts_the_imprint_in_its_direction():
    bench = IndenterBench("sphere", QUIET, sphere_radius=0.006)
    m, d = bench.model, bench.data
    base = imprint_stats(bench.press(2.0, x=0.004).indentation).centroid
    # drag: the x servo target moves while pressing, friction loads the pad along +x
    d.ctrl[0] = 0.004 + 0.003
    import mujoco

    mujoco.mj_step(m, d, nstep=15)
    _image, wrench = bench.sensor.render(m, d)
    assert wrench[1] > 0.1  # shear along +x of the sensor
    dragged = imprint_stats(bench.sensor.last_indentation).centroid
    assert dragged[0] > base[0]


def test_deterministic_for_a_seed_and_no_nan_at_extremes():
    a = IndenterBench("corner", TactileConfig(noise_std=1.5), seed=7).press(2.0, x=0.004).image
    b = IndenterBench("corner", TactileConfig(noise_std=1.5), seed=7).press(2.0, x=0.004).image
    np.testing.assert_array_equal(a, b)
    bench = IndenterBench("sphere", QUIET)
    deep = bench.press(200.0, x=0.004)  # far past the gel thickness
    grazing = bench.press(0.05, x=0.0, y=0.0105)  # at the side of the pad
    for result in (deep, grazing):
        assert np.all(np.isfinite(result.indentation)) and np.all(np.isfinite(result.wrench))
    assert deep.indentation.max() <= QUIET.gel_thickness + 1e-9


def test_tactile_sheet_command_writes_the_grid(tmp_path, capsys):
    import cv2

    from vtdata.cli import main

    out = tmp_path / "sheet.png"
    assert main(["tactile-sheet", "--out", str(out), "--finger", "index", "--no-noise"]) == 0
    sheet = cv2.imread(str(out))
    cfg = TactileConfig()
    assert sheet.shape == (22 + 4 * cfg.height, 4 * cfg.width, 3)  # indenters x (0.05, 0.2, 1, 4 N)
    # the strongest sphere tile differs from the weakest one
    tile = lambda r, c: sheet[22 + r * cfg.height : 22 + (r + 1) * cfg.height - 20, c * cfg.width : (c + 1) * cfg.width]  # noqa: E731
    assert np.abs(tile(0, 3).astype(int) - tile(0, 0)).max() > 30
    assert main(["tactile-sheet", "--out", str(out), "--finger", "pinky"]) == 2
    assert "Available fingers" in capsys.readouterr().err


@pytest.mark.parametrize("finger", ["thumb", "index"])
def test_light_touches_are_visible_above_the_noise(finger):
    from teleop.tactile.sensitivity import detection_threshold

    cfg = TactileConfig()  # the thresholds are judged against its noise (3 std)
    assert detection_threshold("sphere", finger, cfg) <= 0.05  # the 5 mm sphere
    assert detection_threshold("edge", finger, cfg) <= 0.1
    assert detection_threshold("flat", finger, cfg) <= 0.1
    # and not below what the noise hides: a far stiffer gel does not show a 5 mm sphere at 20 mN
    stiff = TactileConfig(gel_modulus=1e8)
    assert detection_threshold("sphere", finger, stiff, forces=[0.02]) is None


def test_the_same_force_on_a_smaller_indenter_presses_deeper():
    small = IndenterBench("sphere", QUIET, sphere_radius=0.0025).press(1.0, x=0.004)
    large = IndenterBench("sphere", QUIET, sphere_radius=0.006).press(1.0, x=0.004)
    assert small.indentation.max() > 1.2 * large.indentation.max()
    assert imprint_stats(small.indentation).area < imprint_stats(large.indentation).area


def test_firm_contacts_keep_their_shape(benches):
    circle = np.pi * (min(QUIET.height, QUIET.width) / 2) ** 2
    for force in (5.0, 10.0):
        edge = imprint_stats(benches["edge"].press(force, x=0.004).indentation)
        assert edge.elongation > 1.5 and abs(edge.orientation - np.pi / 2) < 0.3  # still a line across
        for shape in ("sphere", "corner"):
            result = benches[shape].press(force, x=0.004)
            assert result.indentation.max() <= QUIET.gel_thickness + 1e-9
            assert imprint_stats(result.indentation).area < 0.25 * circle  # not one blob over the image


def test_the_dome_images_the_whole_fingertip_up_to_its_field_of_view():
    from teleop.robot import fingertips
    from teleop.tactile.dome import sensed, surface_map

    tip = next(t for t in fingertips() if t.finger == "index")
    dome = surface_map(tip, QUIET)
    points = dome.points[dome.inside]
    rng = np.random.default_rng(0)
    # random points on the capsule surface (axis x): cylinder and caps
    u = rng.uniform(-tip.half_length - tip.radius, tip.half_length + tip.radius, 4000)
    phi = rng.uniform(0, 2 * np.pi, u.size)
    cap = np.clip(np.abs(u) - tip.half_length, 0, None)
    rad = np.sqrt(np.clip(tip.radius**2 - cap**2, 0, None))
    surf = np.stack([u, rad * np.cos(phi), rad * np.sin(phi)], axis=1)
    inside = sensed(surf, QUIET.dome_fov_deg)
    assert inside.mean() > 0.7  # all but the proximal end
    nearest = np.array([np.min(np.linalg.norm(points - p, axis=1)) for p in surf[inside][:400]])
    assert nearest.max() < 2 * dome.scale.max()  # every sensed point is within two pixels of one imaged


def test_contacts_outside_the_dome_are_reported_apart():
    bench = IndenterBench("sphere", QUIET)
    seen = bench.press(0.5, x=0.004)
    assert seen.wrench[0] == pytest.approx(0.5, rel=0.05) and np.linalg.norm(bench.sensor.last_unsensed) < 1e-9
    hidden = bench.press(0.5, x=-bench.half_length - 0.006)  # on the proximal cap, 147 deg from the tip axis
    assert hidden.wrench[0] == 0 and bench.sensor.last_unsensed[2] == pytest.approx(-0.5, rel=0.05)  # world -z
    np.testing.assert_array_equal(hidden.image, bench.sensor.background)


def test_pixels_outside_the_image_circle_stay_dark():
    bench = IndenterBench("flat", QUIET)
    result = bench.press(8.0, x=0.004)
    dome = bench.sensor.dome
    assert dome is not None and (~dome.inside).any()
    assert np.all(result.image[~dome.inside] == bench.sensor.background[~dome.inside])
    assert bench.sensor.background[~dome.inside].max() < 10


def test_the_sensor_recorded_before_the_dome_still_renders():
    old = TactileConfig(projection="pad", elastomer="linear", noise_std=0.0)
    bench = IndenterBench("sphere", old, sphere_radius=0.006)
    result = bench.press(2.0, x=0.004)
    deepest = min(2.0 / old.stiffness, old.gel_thickness)  # force / stiffness, before the gel's blur spreads it
    assert 0.5 * deepest < result.indentation.max() <= deepest
    assert bench.sensor.dome is None and result.image.shape == (old.height, old.width, 3)


def test_invisible_contacts_are_counted_against_the_datasets_own_noise():
    from teleop.tactile.sensitivity import invisible_contacts

    rng = np.random.default_rng(0)
    background = np.full((40, 50, 3), 100, np.uint8)
    frames = np.clip(100 + rng.normal(0, 3, (60, 40, 50, 3)), 0, 255).astype(np.uint8)  # noise everywhere
    normal = np.zeros(60)
    normal[40:] = 0.5  # 20 contact frames; the first 10 of them show an imprint
    frames[40:50, 10:20, 10:20] = 160
    result = invisible_contacts({"index": frames}, {"index": normal}, {"index": background})
    assert (result.contact_frames, result.invisible) == (20, 10) and result.fraction == 0.5
    assert 5 < result.margin < 60  # above the noise, below the imprint
