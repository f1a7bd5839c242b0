"""Optics of the sensor: LED lighting of the gel, the no-contact background, shear and noise."""

from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

from teleop.tactile.config import TactileConfig

# Three coloured LEDs around the pad, 120 degrees apart, as in GelSight/DIGIT-style sensors.
LED_AZIMUTHS_DEG = (90.0, 210.0, 330.0)
LED_COLORS = np.array([[1.0, 0.25, 0.2], [0.2, 1.0, 0.3], [0.25, 0.35, 1.0]])
BASE_COLOR = np.array([70.0, 70.0, 78.0])


DOME_OUTSIDE = 6.0  # level of the pixels outside a dome's image circle (the dark lens barrel)
VIGNETTE_PX = 8.0  # the fisheye's brightness falls to the barrel over this rim [px] (no hard edge for the codec)


def background(config: TactileConfig) -> np.ndarray:
    """The calibrated no-contact image: LED glow falling off across the gel, ``uint8 (H, W, 3)``;
    a dome sensor's image circle on the dark barrel."""
    h, w = config.height, config.width
    rows, cols = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    if config.projection == "dome":  # the circle's own coordinates, so the glow fills it
        radius = min(h, w) / 2.0
        rows, cols = rows * (h / 2.0) / radius, cols * (w / 2.0) / radius
    image = np.broadcast_to(BASE_COLOR, (h, w, 3)).astype(np.float64)
    az = np.deg2rad(np.array(LED_AZIMUTHS_DEG))
    for k in range(3):
        led_r, led_c = 1.3 * np.cos(az[k]), 1.3 * np.sin(az[k])
        dist = np.hypot(rows - led_r, cols - led_c)
        image += 90.0 * np.exp(-dist / 0.9)[..., None] * LED_COLORS[k]
    if config.projection == "dome":
        rim = np.clip((1.0 - np.hypot(rows, cols)) * radius / VIGNETTE_PX, 0.0, 1.0)
        rim = rim * rim * (3.0 - 2.0 * rim)  # smoothstep: 0 at the circle, 1 a rim's width inside
        image = DOME_OUTSIDE + (image - DOME_OUTSIDE) * rim[..., None]
    return np.ascontiguousarray(np.clip(np.rint(image), 0, 255).astype(np.uint8))  # C order: composing is 30x faster


def spread(indentation: np.ndarray, config: TactileConfig, pixel_size: tuple[float, float]) -> np.ndarray:
    """Elastomer spreading: Gaussian blur with a std tied to the gel thickness [m] -> [m]."""
    sigma_m = config.blur_per_thickness * config.gel_thickness
    sig_r = max(sigma_m / pixel_size[0], 0.3)
    sig_c = max(sigma_m / pixel_size[1], 0.3)
    return cv2.GaussianBlur(indentation, (0, 0), sigmaX=sig_c, sigmaY=sig_r)


def shift(indentation: np.ndarray, shift_m: tuple[float, float], pixel_size: tuple[float, float]) -> np.ndarray:
    """Translate the imprint by a tangential gel displacement (along, across) [m]."""
    dr, dc = shift_m[0] / pixel_size[0], shift_m[1] / pixel_size[1]
    if abs(dr) < 1e-3 and abs(dc) < 1e-3:
        return indentation
    mat = np.array([[1.0, 0.0, dc], [0.0, 1.0, dr]], dtype=np.float32)
    h, w = indentation.shape
    return cv2.warpAffine(
        indentation, mat, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
    )


@functools.lru_cache(maxsize=8)
def _shading_matrix(elevation_deg: float, light_gain: float, darkening: float) -> tuple[np.ndarray, np.ndarray]:
    """``(4, 3)`` weights of (1/norm, grad_r/norm, grad_c/norm, indentation) per colour, and the
    ``(3,)`` offset, of :func:`shade` (``darkening``: levels per metre of indentation)."""
    elev = np.deg2rad(elevation_deg)
    az = np.deg2rad(np.array(LED_AZIMUTHS_DEG))
    lr, lc, lz = np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.full(3, np.sin(elev))
    gains = light_gain * LED_COLORS  # (LED, RGB)
    mixing = np.stack([lz @ gains, -(lr @ gains), -(lc @ gains), np.full(3, -darkening)]).astype(np.float32)
    return mixing, (-(lz @ gains)).astype(np.float32)


def shade(indentation: np.ndarray, config: TactileConfig, pixel_size: tuple[Any, Any]) -> np.ndarray:
    """Intensity change of each pixel caused by the deformed gel, ``float32 (H, W, 3)`` [levels].

    The gel surface height is ``-indentation``; its normal ``(-dz/dr, -dz/dc, 1) / norm`` tilts the
    Lambertian response to each LED, and deeper indentation darkens the pad (less light reaches the
    coated surface). ``pixel_size`` is the surface length of one pixel step (along rows, along
    columns) [m]: two numbers, or two ``(H, W)`` maps where it varies (the dome's fisheye).
    """
    grad_r = np.gradient(indentation, axis=0) * (np.float32(-1.0) / np.asarray(pixel_size[0], dtype=np.float32))
    grad_c = np.gradient(indentation, axis=1) * (np.float32(-1.0) / np.asarray(pixel_size[1], dtype=np.float32))
    inv_norm = 1.0 / np.sqrt(grad_r * grad_r + grad_c * grad_c + np.float32(1.0))
    # Per LED k: cos(n, l_k) - cos(n0, l_k) = (lz - grad_r lr - grad_c lc) / norm - lz, linear in
    # (1/norm, grad_r/norm, grad_c/norm); the colour is that times the LED's gains, summed over LEDs,
    # so the three LEDs and the depth darkening fold into one (H, W, 4) @ (4, RGB) product.
    mixing, offset = _shading_matrix(
        config.led_elevation_deg, config.light_gain, config.depth_darkening / config.gel_thickness
    )
    terms = np.stack([inv_norm, grad_r * inv_norm, grad_c * inv_norm, indentation], axis=-1)  # (H, W, 4)
    delta = terms @ mixing
    delta += offset
    return delta


class NoiseSource:
    """Additive Gaussian sensor noise, quantised to intensity levels.

    Drawing 57k normals per frame would cost more than the rest of the no-contact path, so a bank of
    noise is drawn once and each frame takes a random window of it (every pixel's noise is still
    N(0, std), and a window is independent of the image content).

    Args:
        std: Standard deviation [levels]; 0 disables noise.
        size: Number of values per frame (H x W x 3).
        rng: Generator of the bank and of the per-frame windows.
    """

    BANK_FRAMES = 8

    def __init__(self, std: float, size: int, rng: np.random.Generator) -> None:
        self.std = std
        self.size = size
        self.rng = rng
        self._bank = (
            np.rint(std * rng.standard_normal(size * self.BANK_FRAMES, dtype=np.float32)).astype(np.int16)
            if std > 0
            else None
        )

    def sample(self) -> np.ndarray | None:
        if self._bank is None:
            return None
        start = int(self.rng.integers(0, self._bank.size - self.size))
        return self._bank[start : start + self.size]


def compose(
    background_image: np.ndarray,
    delta: np.ndarray | tuple[tuple[slice, slice], np.ndarray] | None,
    noise: np.ndarray | None,
) -> np.ndarray:
    """Background + shading + noise, quantised to ``uint8``; exactly the background with neither.

    ``delta`` is the shading of the whole image, or ``(window, shading of that window)``.
    """
    if delta is None and noise is None:
        return background_image.copy()
    image = background_image.astype(np.int16)
    if noise is not None:
        image += noise.reshape(image.shape)
    if delta is not None:
        box, values = delta if isinstance(delta, tuple) else ((slice(None), slice(None)), delta)
        image[box] += np.rint(values).astype(np.int16)
    np.clip(image, 0, 255, out=image)
    return image.astype(np.uint8)
