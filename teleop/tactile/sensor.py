"""One simulated vision-based tactile fingertip: geometry + wrench -> RGB image."""

from __future__ import annotations

import time
from collections import defaultdict

import mujoco
import numpy as np

from teleop.robot import Fingertip
from teleop.scene import RAY_GEOM_GROUPS
from teleop.tactile import optics
from teleop.tactile.config import TactileConfig
from teleop.tactile.geometry import RayCaster, indentation_map, pad_rays
from teleop.tactile.wrench import contact_force_world, sensor_wrench


class TactileSensor:
    """Renders the tactile image and contact wrench of one fingertip.

    Names are resolved to ids once here; :meth:`render` does no lookups.

    Args:
        model: Compiled model holding the fingertip and its tactile site.
        tip: The fingertip's pad geometry.
        config: Sensor parameters.
        seed: Seed of the sensor noise.
    """

    def __init__(self, model: mujoco.MjModel, tip: Fingertip, config: TactileConfig, seed: int = 0) -> None:
        self.tip = tip
        self.config = config
        self.site_id = model.site(tip.site).id
        body_id = model.body(tip.body).id
        parent = int(model.body_parentid[body_id])
        own = np.flatnonzero(np.isin(model.geom_bodyid, [body_id, parent]))
        self.tip_geoms = np.zeros(model.ngeom, dtype=bool)
        self.tip_geoms[np.flatnonzero(model.geom_bodyid == body_id)] = True
        self.rays = pad_rays(tip, config)
        cutoff = float(self.rays.surface.max() + config.gel_thickness + 0.01)
        self.caster = RayCaster(model, body_id, own, self.rays, RAY_GEOM_GROUPS, cutoff)
        self.background = optics.background(config)
        self.reseed(seed)
        self.timings: dict[str, float] = defaultdict(float)
        self.last_indentation = np.zeros((config.height, config.width), dtype=np.float32)

    def reseed(self, seed: int) -> None:
        """Restart the noise from ``seed`` (the env does this on every reset)."""
        rng = np.random.default_rng(seed)
        self.noise = optics.NoiseSource(self.config.noise_std, self.background.size, rng)

    def wrench(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Only the wrench ``(normal, shear_x, shear_y)`` [N], without the image (no rays cast)."""
        t0 = time.perf_counter()
        force, _ = contact_force_world(model, data, self.tip_geoms)
        wrench = sensor_wrench(force, data.site_xmat[self.site_id].reshape(3, 3))
        self.timings["wrench"] += time.perf_counter() - t0
        return wrench.astype(np.float32)

    def render(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Image ``uint8 (H, W, 3)`` and wrench ``(normal, shear_x, shear_y)`` [N] of the current state."""
        cfg = self.config
        t0 = time.perf_counter()
        rot = data.site_xmat[self.site_id].reshape(3, 3)
        force, ncontacts = contact_force_world(model, data, self.tip_geoms)
        wrench = sensor_wrench(force, rot)
        t1 = time.perf_counter()
        self.timings["wrench"] += t1 - t0
        delta = None
        indentation = None
        if ncontacts > 0 and wrench[0] > 0:
            gaps = self.caster.gaps(model, data, data.site_xpos[self.site_id], rot)
            t2 = time.perf_counter()
            self.timings["rays"] += t2 - t1
            finite = gaps[np.isfinite(gaps)]
            if finite.size and finite.min() <= cfg.contact_tolerance:
                depth = min(max(wrench[0] / cfg.stiffness, -float(finite.min())), cfg.gel_thickness)
                indentation = indentation_map(gaps, depth, cfg.gel_thickness, (cfg.height, cfg.width))
                shear = cfg.shear_compliance * wrench[1:]
                indentation = optics.shift(indentation, (float(shear[0]), float(shear[1])), self.rays.pixel_size)
                indentation = optics.spread(indentation, cfg, self.rays.pixel_size)
                delta = optics.shade(indentation, cfg, self.rays.pixel_size)
            t1 = time.perf_counter()
            self.timings["shade"] += t1 - t2
        self.last_indentation = (
            indentation if indentation is not None else np.zeros((cfg.height, cfg.width), np.float32)
        )
        image = optics.compose(self.background, delta, self.noise.sample())
        self.timings["compose"] += time.perf_counter() - t1
        return image, wrench.astype(np.float32)
