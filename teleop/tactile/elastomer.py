"""How deep the gel is pressed: a Winkler (bed-of-springs) layer in force balance with the contact.

A thin elastomer layer of thickness ``h`` and modulus ``E`` bonded to a rigid core answers a local
indentation ``i`` with the pressure ``p = (E / h) i``. An object whose surface lies ``g`` beyond the
undeformed gel along each ray (negative where it already penetrates) indents it by
``i = clip(d - g, 0, h)`` once the gel has been pushed ``d`` deep at the object's reference: the gel
conforms to the object. ``d`` is the one depth at which the layer carries the measured normal force:

    F = (E / h) * sum_over_rays( clip(d - g, 0, h) * dA )

so the same force presses a small indenter deeper than a large one (the same force on less area is
more pressure), a light touch of a few millinewtons still shows a shallow imprint, and a firm press
spreads the imprint outward instead of deepening it beyond the gel (where the gel bottoms out the
pressure is carried by the surrounding area).
"""

from __future__ import annotations

import numpy as np

BISECTION_STEPS = 30  # the depth to 2**-30 of the bracket: far below a micrometre


def carried_force(depth: float, gaps: np.ndarray, area: np.ndarray, stiffness: float, thickness: float) -> float:
    """Normal force [N] the layer carries when pressed ``depth`` [m] at the reference.

    Args:
        depth: Indentation reference ``d`` [m] (same origin as ``gaps``).
        gaps: Object distance beyond the undeformed gel per ray ``(N,)`` [m].
        area: Gel area each ray stands for ``(N,)`` [m^2].
        stiffness: Layer stiffness per area ``E / h`` [N/m^3].
        thickness: Gel thickness ``h`` [m]: no ray is indented deeper.
    """
    return float(stiffness * (np.clip(depth - gaps, 0.0, thickness) * area).sum())


def winkler_depth(force: float, gaps: np.ndarray, area: np.ndarray, stiffness: float, thickness: float) -> float:
    """The depth ``d`` [m] at which the layer carries ``force`` [N] (see the module docstring).

    Rays farther than two gel thicknesses beyond the closest one cannot take part below saturation;
    past that (an object pressed through the whole layer everywhere it covers) the depth is capped
    there. Returns ``min(gaps)`` (an imprint of zero depth) for ``force <= 0``.
    """
    finite = np.isfinite(gaps)
    g = gaps[finite]
    a = area[finite]
    if g.size == 0:
        return float("inf")
    lo = float(g.min())
    if force <= 0:
        return lo
    near = g <= lo + 2.0 * thickness
    g, a = g[near], a[near]
    hi = lo + 2.0 * thickness
    if carried_force(hi, g, a, stiffness, thickness) <= force:
        return hi
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if stiffness * (np.clip(mid - g, 0.0, thickness) * a).sum() < force:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
