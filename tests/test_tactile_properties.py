"""Physical properties of the simulated tactile sensor, on a one-pad bench."""

import numpy as np
import pytest

from teleop.tactile import TactileConfig
from teleop.tactile.indenter import INDENTERS, IndenterBench
from teleop.tactile.moments import imprint_stats

QUIET = TactileConfig(noise_std=0.0)


@pytest.fixture(scope="module")
def benches():
    return {shape: IndenterBench(shape, QUIET) for shape in INDENTERS}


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
    stats = {s: imprint_stats(benches[s].press(3.0, x=0.004).indentation) for s in INDENTERS}
    # an edge across the finger: elongated across (major axis along the columns)
    assert stats["edge"].elongation > 1.5
    assert abs(stats["edge"].orientation - np.pi / 2) < 0.3
    # a flat face on the curved pad: a band along the finger (major axis along the rows)
    assert stats["flat"].elongation > 1.5
    assert min(stats["flat"].orientation, np.pi - stats["flat"].orientation) < 0.3
    # sphere and corner: compact, the corner's much smaller at the same force
    assert stats["sphere"].elongation < 1.3 and stats["corner"].elongation < 1.3
    assert stats["corner"].area < 0.7 * stats["sphere"].area
    assert stats["flat"].area > stats["sphere"].area


def test_shear_shifts_the_imprint_in_its_direction():
    bench = IndenterBench("sphere", QUIET)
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
    assert sheet.shape == (22 + 4 * cfg.height, 3 * cfg.width, 3)
    # the strongest sphere tile differs from the weakest one
    tile = lambda r, c: sheet[22 + r * cfg.height : 22 + (r + 1) * cfg.height - 20, c * cfg.width : (c + 1) * cfg.width]  # noqa: E731
    assert np.abs(tile(0, 2).astype(int) - tile(0, 0)).max() > 30
    assert main(["tactile-sheet", "--out", str(out), "--finger", "pinky"]) == 2
    assert "Available fingers" in capsys.readouterr().err
