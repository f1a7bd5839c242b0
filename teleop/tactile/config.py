"""Parameters of the simulated tactile sensor, with units."""

from __future__ import annotations

from dataclasses import dataclass

from teleop.config import require


@dataclass
class TactileConfig:
    """One sensor's optics, elastomer and rendering parameters.

    Attributes:
        height: Image height [px] (rows run along the finger, toward the tip).
        width: Image width [px] (columns run across the pad).
        ray_stride: Cast one ray per ``ray_stride x ray_stride`` pixels; the gap map is upsampled.
        fov_along_deg: Pad coverage along the finger, as (min, max) tilt of the inner camera [deg].
        fov_across_deg: Half-coverage across the pad [deg].
        gel_thickness: Elastomer thickness; caps the indentation and sets the blur [m].
        stiffness: Normal stiffness of the gel: indentation = force / stiffness [N/m].
        contact_tolerance: Largest gap between object and pad still counted as touching [m].
        blur_per_thickness: Std of the elastomer's spreading kernel, as a fraction of gel thickness.
        shear_compliance: Tangential shift of the imprint per newton of shear [m/N].
        led_elevation_deg: Elevation of the internal LEDs above the gel plane [deg].
        light_gain: Intensity change per unit change of the surface normal's cosine [levels].
        depth_darkening: Darkening at full-thickness indentation [levels].
        noise_std: Std of additive Gaussian sensor noise [levels]; 0 disables noise.
    """

    height: int = 120
    width: int = 160
    ray_stride: int = 2
    fov_along_deg: tuple[float, float] = (-12.0, 65.0)
    fov_across_deg: float = 60.0
    gel_thickness: float = 0.003
    stiffness: float = 2000.0
    contact_tolerance: float = 0.001
    blur_per_thickness: float = 0.35
    shear_compliance: float = 0.0004
    led_elevation_deg: float = 35.0
    light_gain: float = 220.0
    depth_darkening: float = 60.0
    noise_std: float = 1.5

    def __post_init__(self) -> None:
        require(
            self.height >= 8 and self.width >= 8,
            f"tactile image must be at least 8x8 px, got {self.height}x{self.width}",
        )
        require(self.ray_stride >= 1, f"ray_stride must be >= 1, got {self.ray_stride}")
        lo, hi = self.fov_along_deg
        require(-80 < lo < hi < 80, f"fov_along_deg must satisfy -80 < min < max < 80, got {self.fov_along_deg}")
        require(0 < self.fov_across_deg < 80, f"fov_across_deg must be in (0, 80), got {self.fov_across_deg}")
        require(self.gel_thickness > 0, "gel_thickness must be > 0 [m]")
        require(self.stiffness > 0, "stiffness must be > 0 [N/m]")
        require(self.noise_std >= 0, "noise_std must be >= 0")
