"""One simulated vision-based tactile fingertip: geometry + wrench -> RGB image."""

from __future__ import annotations

import time
from collections import defaultdict

import cv2
import mujoco
import numpy as np

from teleop.robot import Fingertip
from teleop.scene import RAY_GEOM_GROUPS
from teleop.tactile import optics
from teleop.tactile.config import TactileConfig
from teleop.tactile.dome import DomeGeometry, dome_rays, surface_map
from teleop.tactile.elastomer import winkler_depth
from teleop.tactile.geometry import RayCaster, pad_rays
from teleop.tactile.wrench import ContactForces, contact_forces, dome_wrench, sensor_wrench


class TactileSensor:
    """Renders the tactile image and contact wrench of one fingertip.

    Names are resolved to ids once here; :meth:`render` does no lookups. A dome sensor counts only
    the contacts it images in its wrench; the force of the others (at the proximal end, outside the
    field of view) is :attr:`last_unsensed` after each call.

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
        self.dome: DomeGeometry | None = None
        self.ray_area: np.ndarray | None = None
        self._fov_cos: float | None = None
        if config.projection == "dome":
            self.rays, self.ray_area = dome_rays(tip, config)
            self.dome = surface_map(tip, config)
            self._scale = (self.dome.scale[0].astype(np.float32), self.dome.scale[1].astype(np.float32))
            self._tangents = (np.gradient(self.dome.points, axis=0), np.gradient(self.dome.points, axis=1))
            self._inside = self.dome.inside.astype(np.float32)
            self._fov_cos = float(np.cos(np.deg2rad(config.dome_fov_deg) / 2.0))
        else:
            self.rays = pad_rays(tip, config)
        cutoff = float(self.rays.surface.max() + config.gel_thickness + 0.01)
        self.caster = RayCaster(model, body_id, own, self.rays, RAY_GEOM_GROUPS, cutoff)
        self.background = optics.background(config)
        self.reseed(seed)
        self.timings: dict[str, float] = defaultdict(float)
        self.last_indentation = np.zeros((config.height, config.width), dtype=np.float32)
        self.last_unsensed = np.zeros(3)

    def reseed(self, seed: int) -> None:
        """Restart the noise from ``seed`` (the env does this on every reset)."""
        rng = np.random.default_rng(seed)
        self.noise = optics.NoiseSource(self.config.noise_std, self.background.size, rng)

    def surface_points(self) -> np.ndarray:
        """The surface point each pixel images ``(H, W, 3)``, sensor frame [m] (NaN where none).

        For the dome this is :func:`teleop.tactile.dome.surface_map`; for the pad, each pixel's ray
        through the undeformed pad.
        """
        if self.dome is not None:
            return self.dome.points.copy()
        cfg = self.config
        coarse = (self.rays.directions * self.rays.surface[:, None]).reshape(*self.rays.shape, 3).astype(np.float32)
        return cv2.resize(coarse, (cfg.width, cfg.height), interpolation=cv2.INTER_LINEAR).astype(np.float64)

    def _forces(self, data: mujoco.MjData, model: mujoco.MjModel, rot: np.ndarray) -> tuple[ContactForces, np.ndarray]:
        forces = contact_forces(model, data, self.tip_geoms, data.site_xpos[self.site_id], rot, self._fov_cos)
        self.last_unsensed = forces.unsensed
        wrench = dome_wrench(forces, rot) if self.dome is not None else sensor_wrench(forces.sensed, rot)
        return forces, wrench

    def wrench(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Only the wrench ``(normal, shear_x, shear_y)`` [N], without the image (no rays cast)."""
        t0 = time.perf_counter()
        _, wrench = self._forces(data, model, data.site_xmat[self.site_id].reshape(3, 3))
        self.timings["wrench"] += time.perf_counter() - t0
        return wrench.astype(np.float32)

    def _depth(self, gaps: np.ndarray, g_min: float, normal: float) -> float:
        """Indentation at the closest point [m], from the elastomer model."""
        cfg = self.config
        if cfg.elastomer == "winkler" and self.ray_area is not None:
            return winkler_depth(normal, gaps.ravel(), self.ray_area, cfg.layer_stiffness, cfg.gel_thickness) - g_min
        if cfg.elastomer == "winkler":  # the pad: every coarse cell stands for one pixel block
            area = np.full(gaps.size, self.rays.pixel_size[0] * self.rays.pixel_size[1] * cfg.ray_stride**2)
            return winkler_depth(normal, gaps.ravel(), area, cfg.layer_stiffness, cfg.gel_thickness) - g_min
        return min(max(normal / cfg.stiffness, -g_min), cfg.gel_thickness)

    def _shear_pixels(self, sub: np.ndarray, box: tuple[slice, slice], shear: np.ndarray) -> tuple[float, float]:
        """The imprint's shift (rows, cols) [m in pixel-size units] for a gel displacement ``shear``
        (site x, site y) [m]: on the dome, through the surface map's tangent vectors at the imprint."""
        if self.dome is None:
            return float(shear[0]), float(shear[1])
        if not np.any(shear):
            return 0.0, 0.0
        r, c = np.unravel_index(int(np.argmax(sub)), sub.shape)
        r, c = r + box[0].start, c + box[1].start
        basis = np.stack([self._tangents[0][r, c], self._tangents[1][r, c]], axis=1)  # (3, 2) [m per pixel]
        if not np.all(np.isfinite(basis)):
            return 0.0, 0.0
        gram = basis.T @ basis  # least squares: the pixel steps whose surface motion best matches
        steps = np.linalg.solve(gram + 1e-18 * np.eye(2), basis.T @ np.array([shear[0], shear[1], 0.0]))
        return float(steps[0] * self.rays.pixel_size[0]), float(steps[1] * self.rays.pixel_size[1])

    def _imprint_window(self, coarse: np.ndarray) -> tuple[tuple[slice, slice], np.ndarray]:
        """The full-resolution window the imprint can reach after shear and blur, and the indentation
        in it (the coarse map upsampled there only; the rest of the image stays the background).

        The window is whole coarse cells with a margin of zero cells, so the upsampled values equal
        those of upsampling the whole map (bilinear reads one neighbouring cell)."""
        cfg = self.config
        stride_r = cfg.height / coarse.shape[0]
        stride_c = cfg.width / coarse.shape[1]
        rows = np.flatnonzero(coarse.any(axis=1))
        cols = np.flatnonzero(coarse.any(axis=0))
        sigma = cfg.blur_per_thickness * cfg.gel_thickness / min(self.rays.pixel_size)
        reach = 4 * sigma + cfg.shear_compliance * 20.0 / min(self.rays.pixel_size)  # blur + a 20 N shear [px]
        pad_r = int(np.ceil(reach / stride_r)) + 2
        pad_c = int(np.ceil(reach / stride_c)) + 2
        r0, r1 = max(int(rows[0]) - pad_r, 0), min(int(rows[-1]) + pad_r + 1, coarse.shape[0])
        c0, c1 = max(int(cols[0]) - pad_c, 0), min(int(cols[-1]) + pad_c + 1, coarse.shape[1])
        box = (slice(round(r0 * stride_r), round(r1 * stride_r)), slice(round(c0 * stride_c), round(c1 * stride_c)))
        size = (box[1].stop - box[1].start, box[0].stop - box[0].start)
        return box, cv2.resize(coarse[r0:r1, c0:c1], size, interpolation=cv2.INTER_LINEAR)

    def render(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Image ``uint8 (H, W, 3)`` and wrench ``(normal, shear_x, shear_y)`` [N] of the current state."""
        cfg = self.config
        t0 = time.perf_counter()
        rot = data.site_xmat[self.site_id].reshape(3, 3)
        forces, wrench = self._forces(data, model, rot)
        t1 = time.perf_counter()
        self.timings["wrench"] += t1 - t0
        delta = None
        indentation = None
        if forces.count > 0 and wrench[0] > 0:
            gaps = self.caster.gaps(model, data, data.site_xpos[self.site_id], rot)
            t2 = time.perf_counter()
            self.timings["rays"] += t2 - t1
            finite = gaps[np.isfinite(gaps)]
            if finite.size and finite.min() <= cfg.contact_tolerance:
                g_min = float(finite.min())
                depth = self._depth(gaps, g_min, float(wrench[0]))
                coarse = np.clip(depth - (gaps - g_min), 0.0, cfg.gel_thickness).astype(np.float32)  # inf gaps -> 0
                if coarse.any():
                    box, sub = self._imprint_window(coarse)  # shear, blur and shading only where the imprint is
                    shift = self._shear_pixels(sub, box, cfg.shear_compliance * wrench[1:])
                    sub = optics.shift(sub, shift, self.rays.pixel_size)
                    sub = optics.spread(sub, cfg, self.rays.pixel_size)
                    scale: tuple = self.rays.pixel_size
                    if self.dome is not None:
                        sub *= self._inside[box]  # the barrel outside the image circle shows nothing
                        scale = (self._scale[0][box], self._scale[1][box])
                    indentation = np.zeros((cfg.height, cfg.width), np.float32)
                    indentation[box] = sub
                    delta_box = optics.shade(sub, cfg, scale)
                    if self.dome is not None:
                        delta_box *= self._inside[box][..., None]
                    delta = (box, delta_box)
            t1 = time.perf_counter()
            self.timings["shade"] += t1 - t2
        self.last_indentation = (
            indentation if indentation is not None else np.zeros((cfg.height, cfg.width), np.float32)
        )
        image = optics.compose(self.background, delta, self.noise.sample())
        self.timings["compose"] += time.perf_counter() - t1
        return image, wrench.astype(np.float32)
