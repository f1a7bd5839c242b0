"""Optics of the sensor: LED lighting of the gel, the no-contact background, shear and noise."""

from __future__ import annotations

import cv2
import numpy as np

from teleop.tactile.config import TactileConfig

# Three coloured LEDs around the pad, 120 degrees apart, as in GelSight/DIGIT-style sensors.
LED_AZIMUTHS_DEG = (90.0, 210.0, 330.0)
LED_COLORS = np.array([[1.0, 0.25, 0.2], [0.2, 1.0, 0.3], [0.25, 0.35, 1.0]])
BASE_COLOR = np.array([70.0, 70.0, 78.0])


def led_directions(config: TactileConfig) -> np.ndarray:
    """Unit vectors from the gel toward each LED in image coordinates (row, col, out), ``(3, 3)``."""
    elev = np.deg2rad(config.led_elevation_deg)
    az = np.deg2rad(np.array(LED_AZIMUTHS_DEG))
    return np.stack([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.full(3, np.sin(elev))], axis=1)


def background(config: TactileConfig) -> np.ndarray:
    """The calibrated no-contact image: LED glow falling off across the flat gel, ``uint8 (H, W, 3)``."""
    h, w = config.height, config.width
    rows, cols = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    image = np.broadcast_to(BASE_COLOR, (h, w, 3)).astype(np.float64)
    az = np.deg2rad(np.array(LED_AZIMUTHS_DEG))
    for k in range(3):
        led_r, led_c = 1.3 * np.cos(az[k]), 1.3 * np.sin(az[k])
        dist = np.hypot(rows - led_r, cols - led_c)
        image += 90.0 * np.exp(-dist / 0.9)[..., None] * LED_COLORS[k]
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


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


def shade(indentation: np.ndarray, config: TactileConfig, pixel_size: tuple[float, float]) -> np.ndarray:
    """Intensity change of each pixel caused by the deformed gel, ``float32 (H, W, 3)`` [levels].

    The gel surface height is ``-indentation``; its normal tilts the Lambertian response to each
    LED, and deeper indentation darkens the pad (less light reaches the coated surface).
    """
    grad_r = np.gradient(-indentation, axis=0) / pixel_size[0]
    grad_c = np.gradient(-indentation, axis=1) / pixel_size[1]
    norm = np.sqrt(grad_r**2 + grad_c**2 + 1.0)
    normal = np.stack([-grad_r / norm, -grad_c / norm, 1.0 / norm], axis=-1)  # (H, W, 3)
    leds = led_directions(config)  # (3, 3)
    flat = leds[:, 2]  # n0 = (0, 0, 1)
    response = normal @ leds.T - flat  # (H, W, 3 LEDs)
    delta = config.light_gain * response @ LED_COLORS  # (H, W, RGB)
    delta -= (config.depth_darkening / config.gel_thickness) * indentation[..., None]
    return delta.astype(np.float32)


def compose(
    background_image: np.ndarray, delta: np.ndarray | None, noise_std: float, rng: np.random.Generator
) -> np.ndarray:
    """Background + shading + noise, quantised to ``uint8``; exactly the background with neither."""
    if delta is None and noise_std == 0:
        return background_image.copy()
    image = background_image.astype(np.float32)
    if delta is not None:
        image += delta
    if noise_std > 0:
        image += rng.normal(0.0, noise_std, size=image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
