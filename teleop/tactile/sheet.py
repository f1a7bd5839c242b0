"""A contact sheet of tactile images: indenters x forces, one block per finger."""

from __future__ import annotations

import cv2
import numpy as np

from teleop.robot import FINGERS
from teleop.tactile.config import TactileConfig
from teleop.tactile.indenter import INDENTERS, IndenterBench

SHEET_FORCES = (0.5, 1.5, 4.0)  # [N]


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
