"""A contact sheet of tactile images: indenters x forces, one block per finger."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import numpy as np

from teleop.robot import FINGERS
from teleop.tactile.config import TactileConfig
from teleop.tactile.indenter import INDENTERS, IndenterBench

SHEET_FORCES = (0.05, 0.2, 1.0, 4.0)  # [N]


def contact_sheet(
    config: TactileConfig | None = None, fingers: tuple[str, ...] = FINGERS, x: float = 0.004
) -> np.ndarray:
    """RGB ``uint8`` image: per finger a block of rows = indenters, columns = forces, labelled.

    Args:
        config: Sensor parameters (defaults, noise included).
        fingers: Fingers to show (their pads differ in size).
        x: Contact position along the pad, from the capsule centre toward the tip [m].
    """
    config = config if config is not None else TactileConfig()
    h = config.height
    blocks = []
    for finger in fingers:
        rows = []
        for shape in INDENTERS:
            bench = IndenterBench(shape, config, seed=0, finger=finger)
            tiles = []
            for force in SHEET_FORCES:
                tile = bench.press(force, x=x).image.copy()
                cv2.putText(
                    tile,
                    f"{shape} {force:g} N",
                    (4, h - 6),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.38,
                    (255, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
                tiles.append(tile)
            rows.append(np.concatenate(tiles, axis=1))
        block = np.concatenate(rows, axis=0)
        header = np.full((22, block.shape[1], 3), 30, dtype=np.uint8)
        cv2.putText(header, finger, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        blocks.append(np.concatenate([header, block], axis=0))
        blocks.append(np.full((block.shape[0] + 22, 6, 3), 255, dtype=np.uint8))
    return np.concatenate(blocks[:-1], axis=1)


def curve_plot(path: Path, forces: list[float], series: dict[str, list[int]]) -> None:
    """Imprint area [px] against force [N] (log x axis), one line per indenter, as a PNG (OpenCV only)."""
    width, height, margin = 560, 340, 56
    img = np.full((height, width, 3), 255, np.uint8)
    lo, hi = np.log10(min(forces)), np.log10(max(forces))
    top = max(max(v) for v in series.values()) or 1

    def pt(force: float, area: float) -> tuple[int, int]:
        x = margin + (width - 2 * margin) * (np.log10(force) - lo) / max(hi - lo, 1e-9)
        y = height - margin - (height - 2 * margin) * area / top
        return int(x), int(y)

    black = (0, 0, 0)
    cv2.line(img, (margin, margin), (margin, height - margin), black, 1)
    cv2.line(img, (margin, height - margin), (width - margin, height - margin), black, 1)
    for f in forces:
        x, _ = pt(f, 0)
        cv2.putText(img, f"{f:g}", (x - 10, height - margin + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.35, black, 1)
    for frac in (0.0, 0.5, 1.0):
        _, y = pt(forces[0], top * frac)
        cv2.putText(img, f"{top * frac:.0f}", (6, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, black, 1)
    colours = [(40, 39, 214), (44, 160, 44), (180, 119, 31), (14, 127, 255)]
    for k, (name, areas) in enumerate(series.items()):
        points = [pt(f, a) for f, a in zip(forces, areas, strict=True)]
        for a, b in itertools.pairwise(points):
            cv2.line(img, a, b, colours[k % 4], 2, cv2.LINE_AA)
        cv2.putText(
            img, name, (width - margin - 60, margin + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colours[k % 4], 1
        )
    cv2.putText(
        img, "visible imprint area [px] vs normal force [N]", (margin, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.5, black, 1
    )
    cv2.imwrite(str(path), img)
