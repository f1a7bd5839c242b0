"""Parameters of the simulated tactile sensor, with units."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from teleop.config import require

PROJECTIONS = ("dome", "pad")
ELASTOMERS = ("winkler", "linear")


@dataclass
class TactileConfig:
    """One sensor's optics, elastomer and rendering parameters.

    Two optics: ``projection="dome"`` (the default, Digit-360-like) images the whole fingertip dome
    through an equidistant fisheye looking along the finger (:mod:`teleop.tactile.dome`: image
    centre = the tip, rows toward the pad side, columns across; a circle of ``min(H, W)`` px);
    ``"pad"`` (recordings made before the dome) images a front pad through a pinhole (rows along the
    finger toward the tip, columns across). Two gels: ``elastomer="winkler"`` (the default) presses
    the gel as deep as a layer of ``gel_modulus`` must be to carry the measured force
    (:mod:`teleop.tactile.elastomer`); ``"linear"`` (before) presses it ``force / stiffness`` deep.

    Attributes:
        height: Image height [px].
        width: Image width [px].
        ray_stride: Cast one ray per ``ray_stride x ray_stride`` pixels; the gap map is upsampled.
        projection: ``"dome"`` (fisheye over the fingertip) or ``"pad"`` (pinhole over a front pad).
        dome_fov_deg: Full field of view of the dome's fisheye [deg]: it sees every surface point up
            to half of it from the tip axis; contacts beyond are outside the sensor.
        fov_along_deg: ``pad`` only: coverage along the finger, as (min, max) tilt of the inner camera [deg].
        fov_across_deg: ``pad`` only: half-coverage across the pad [deg].
        elastomer: ``"winkler"`` (force balance of a gel layer) or ``"linear"`` (one spring).
        gel_modulus: ``winkler`` only: effective compressive modulus of the gel [Pa]; the layer's
            pressure is ``gel_modulus / gel_thickness`` times the local indentation.
        gel_thickness: Elastomer thickness; caps the indentation and sets the blur [m].
        stiffness: ``linear`` only: normal stiffness of the gel: indentation = force / stiffness [N/m].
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
    projection: str = field(default="dome", metadata={"choices": PROJECTIONS})
    dome_fov_deg: float = 270.0
    fov_along_deg: tuple[float, float] = (-12.0, 65.0)
    fov_across_deg: float = 60.0
    elastomer: str = field(default="winkler", metadata={"choices": ELASTOMERS})
    gel_modulus: float = 5.0e4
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
        require(
            self.projection in PROJECTIONS,
            f"projection must be one of {', '.join(PROJECTIONS)}, got {self.projection!r}",
        )
        require(
            self.elastomer in ELASTOMERS, f"elastomer must be one of {', '.join(ELASTOMERS)}, got {self.elastomer!r}"
        )
        require(0 < self.dome_fov_deg < 360, f"dome_fov_deg must be in (0, 360), got {self.dome_fov_deg}")
        require(self.gel_modulus > 0, "gel_modulus must be > 0 [Pa]")
        require(self.ray_stride >= 1, f"ray_stride must be >= 1, got {self.ray_stride}")
        lo, hi = self.fov_along_deg
        require(-80 < lo < hi < 80, f"fov_along_deg must satisfy -80 < min < max < 80, got {self.fov_along_deg}")
        require(0 < self.fov_across_deg < 80, f"fov_across_deg must be in (0, 80), got {self.fov_across_deg}")
        require(self.gel_thickness > 0, "gel_thickness must be > 0 [m]")
        require(self.stiffness > 0, "stiffness must be > 0 [N/m]")
        require(self.noise_std >= 0, "noise_std must be >= 0")

    @property
    def layer_stiffness(self) -> float:
        """Pressure per indentation of the Winkler layer, ``gel_modulus / gel_thickness`` [N/m^3]."""
        return self.gel_modulus / self.gel_thickness

    @staticmethod
    def upgrade(values: dict[str, Any]) -> dict[str, Any]:
        """Fields of a sensor recorded before the dome and the Winkler gel: a complete recorded config
        (it names ``fov_along_deg`` and ``stiffness``) without ``projection`` was a pad with a linear gel."""
        if "projection" not in values and {"fov_along_deg", "stiffness"} <= set(values):
            return {**values, "projection": "pad", "elastomer": "linear"}
        return values
