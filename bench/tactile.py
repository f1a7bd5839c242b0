"""Tactile sensor speed and sensitivity.

Usage: python bench/tactile.py [--frames 200] [--height 120 --width 160] [--curve curve.png]
                               [--record N [--record-dir DIR]] [--datasets DIR ...]
Speed: each of the four sensors (thumb, index, middle, ring) is pressed by a sphere (the in-contact path: rays,
indentation, shading) and, separately, left untouched (the no-contact path: background + noise); the sensor
recorded before the dome (``projection="pad", elastomer="linear"``, through today's code) runs in the same
process as the baseline.
Sensitivity: the detection threshold per indenter and finger (the smallest force whose noise-free imprint
differs from the background by more than 3 noise std on at least 5 pixels), imprint area against force
(``--curve`` draws it), and, over recorded datasets (``--datasets``, or ``--record N`` episodes of each of push,
wipe_cloth, press_button and stack_cubes), the share of contact frames (normal > 0.1 N) with no visible imprint.
Prints the figures and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2
import numpy as np

from teleop.robot import FINGERS
from teleop.tactile import TactileConfig
from teleop.tactile.indenter import IndenterBench

cv2.setNumThreads(1)
CONTACT_TASKS = ("push", "wipe_cloth", "press_button", "stack_cubes")


def measure(benches: list[IndenterBench], frames: int) -> tuple[float, dict[str, float]]:
    for bench in benches:
        bench.sensor.timings.clear()
    start = time.perf_counter()
    for _ in range(frames):
        for bench in benches:
            bench.sensor.render(bench.model, bench.data)
    wall = time.perf_counter() - start
    stages: dict[str, float] = {}
    for bench in benches:
        for key, value in bench.sensor.timings.items():
            stages[key] = stages.get(key, 0.0) + value
    n = frames * len(benches)
    return n / wall, {k: round(1e3 * v / n, 4) for k, v in stages.items()}


def depth_render_ms(bench: IndenterBench, size: tuple[int, int], frames: int) -> float:
    """The alternative to ray casting: an offscreen depth render from inside the pad [ms/frame]."""
    import mujoco

    renderer = mujoco.Renderer(bench.model, height=size[0], width=size[1])
    renderer.enable_depth_rendering()
    start = time.perf_counter()
    for _ in range(frames):
        renderer.update_scene(bench.data, camera="inner")
        renderer.render()
    elapsed = time.perf_counter() - start
    renderer.close()
    return 1e3 * elapsed / frames


def speed(config: TactileConfig, frames: int) -> dict:
    contact = [IndenterBench("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for bench in contact:
        bench.press(2.0, x=0.004)
    free = [IndenterBench("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for bench in free:
        bench.press(0.0)
    fps_contact, split_contact = measure(contact, frames)
    fps_free, split_free = measure(free, frames)
    return {"contact_frames_per_s": round(fps_contact, 1), "no_contact_frames_per_s": round(fps_free, 1),
            "contact_ms_per_frame": split_contact, "no_contact_ms_per_frame": split_free, "bench": contact[1]}  # fmt: skip


def record_datasets(episodes: int, folder: Path) -> list[Path]:
    from vtdata.collect.record import RecordConfig, record

    roots = []
    for task in CONTACT_TASKS:
        root = folder / task
        if not (root / "meta" / "info.json").is_file():
            record(RecordConfig(task=task, episodes=episodes, out=root, seed=0, failure_rate=0.0, exist="overwrite"))
        roots.append(root)
    return roots


def dataset_invisible(root: Path) -> dict:
    from teleop.tactile.sensitivity import invisible_contacts
    from vtdata.dataset.reader import VtDataset
    from vtdata.dataset.schema import FORCE_KEY, tactile_key

    ds = VtDataset(root)
    totals: dict = {"contact_frames": 0, "invisible": 0, "margins": []}
    names = ds.feature_names(FORCE_KEY)
    for i in range(ds.total_episodes):
        ep = ds.episode(i, videos=[tactile_key(f) for f in ds.fingers])
        force = ep.columns[FORCE_KEY]
        normal = {f: force[:, names.index(f"{f}.normal")] for f in ds.fingers}
        images = {f: ep.videos[tactile_key(f)] for f in ds.fingers}
        result = invisible_contacts(images, normal, ds.backgrounds)
        totals["contact_frames"] += result.contact_frames
        totals["invisible"] += result.invisible
        totals["margins"].append(result.margin)
    n = totals["contact_frames"]
    return {"task": ds.task, "episodes": ds.total_episodes, "contact_frames": n, "invisible": totals["invisible"],
            "invisible_fraction": totals["invisible"] / n if n else None,
            "margin_levels": float(np.max(totals["margins"])) if totals["margins"] else None}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--curve", type=Path, help="draw imprint area against force into this PNG")
    parser.add_argument("--record", type=int, default=0, help="record N episodes of each contact-rich task first")
    parser.add_argument("--record-dir", type=Path, help="where --record writes (default: a temporary folder)")
    parser.add_argument("--datasets", type=Path, nargs="*", default=[], help="recorded datasets to measure")
    args = parser.parse_args()
    from teleop.tactile.indenter import INDENTERS
    from teleop.tactile.sensitivity import detection_threshold, imprint_curve

    config = TactileConfig(height=args.height, width=args.width)
    baseline_cfg = TactileConfig(height=args.height, width=args.width, projection="pad", elastomer="linear")
    now, before = speed(config, args.frames), speed(baseline_cfg, args.frames)
    rows = max(2, args.height // config.ray_stride), max(2, args.width // config.ray_stride)
    depth_ms = depth_render_ms(now.pop("bench"), rows, args.frames)
    before.pop("bench")
    rays_ms = now["contact_ms_per_frame"].get("rays", 0.0)
    print(f"resolution {args.height}x{args.width}, {len(FINGERS)} sensors, one core")
    for name, r in (("dome", now), ("pad", before)):
        print(
            f"{name:13s} in contact : {r['contact_frames_per_s']:8.0f} sensor-frames/s  ms/frame by stage {r['contact_ms_per_frame']}"
        )
        print(f"{name:13s} no contact : {r['no_contact_frames_per_s']:8.0f} sensor-frames/s  ms/frame by stage {r['no_contact_ms_per_frame']}")  # fmt: skip
    print(f"dome / pad in contact: {now['contact_frames_per_s'] / before['contact_frames_per_s']:.2f}x")
    print(
        f"geometry   : rays {rays_ms:.3f} ms vs offscreen depth render {depth_ms:.3f} ms per sensor-frame "
        f"at {rows[0]}x{rows[1]} (ray casting is {depth_ms / max(rays_ms, 1e-9):.1f}x faster)"
    )
    thresholds = {s: {f: detection_threshold(s, f, config) for f in FINGERS} for s in INDENTERS}
    before_thresholds = {s: detection_threshold(s, "index", baseline_cfg) for s in INDENTERS}
    print("detection threshold [N] (noise-free imprint > 3 noise std on >= 5 px; 5 mm sphere):")
    for s in INDENTERS:
        print(f"  {s:7s} " + "  ".join(f"{f} {_fmt(t)}" for f, t in thresholds[s].items()) + f"   (pad before, index: {_fmt(before_thresholds[s])})")  # fmt: skip
    forces = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0]
    curves = {s: imprint_curve(s, forces, config=config) for s in INDENTERS}
    print("visible imprint area [px] against force [N], index finger:")
    print("  force   " + " ".join(f"{f:>6g}" for f in forces))
    for s in INDENTERS:
        print(f"  {s:7s} " + " ".join(f"{p['visible_px']:>6d}" for p in curves[s]))
    if args.curve:
        from teleop.tactile.sheet import curve_plot

        curve_plot(args.curve, forces, {s: [p["visible_px"] for p in c] for s, c in curves.items()})
        print(f"curve: {args.curve}")
    roots = list(args.datasets)
    if args.record:
        import tempfile

        folder = args.record_dir or Path(tempfile.mkdtemp(prefix="vtdata-tactile-"))
        roots += record_datasets(args.record, folder)
    invisible = [dataset_invisible(r) for r in roots]
    for r in invisible:
        frac = "n/a" if r["invisible_fraction"] is None else f"{100 * r['invisible_fraction']:.1f} %"
        print(f"{r['task']:13s} {r['episodes']} episodes: {r['contact_frames']} contact finger-frames (> 0.1 N), "
              f"invisible {r['invisible']} ({frac}); no-contact margin {r['margin_levels']} levels")  # fmt: skip
    print(json.dumps({"resolution": [args.height, args.width], "sensors": len(FINGERS), "dome": now,
                      "pad_before": before, "depth_render_ms_per_frame": round(depth_ms, 4), "rays_ms_per_frame": rays_ms,
                      "thresholds_n": thresholds, "pad_before_thresholds_n": before_thresholds,
                      "curves": curves, "datasets": invisible}))  # fmt: skip


def _fmt(value: float | None) -> str:
    return "none<=2N" if value is None else f"{value:.3f}"


if __name__ == "__main__":
    main()
