"""The Rerun layout for visuo-tactile episodes."""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb


def episode_blueprint(fingers: Sequence[str]) -> rrb.Blueprint:
    """Scene camera and the four tactile streams (raw and contact map) on the left; the 3D world and
    the time series on the right."""
    tactile = rrb.Horizontal(
        *[
            rrb.Vertical(
                rrb.Spatial2DView(origin=f"tactile/{f}/image", name=f"{f}"),
                rrb.Spatial2DView(origin=f"tactile/{f}/contact", name=f"{f} contact"),
            )
            for f in fingers
        ]
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="plots/action", name="action"),
        rrb.TimeSeriesView(origin="plots/normal_force", name="normal force [N]"),
        rrb.TimeSeriesView(origin="plots/state", name="hand state, success"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="scene", name="scene camera"), tactile, row_shares=[2, 2]),
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="world"), plots, row_shares=[3, 2]),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def rollouts_blueprint(models: Sequence[str], entity: str = "rollout") -> rrb.Blueprint:
    """One row per model: real and imagined frames side by side, and the per-frame error."""
    rows = [
        rrb.Horizontal(
            rrb.Spatial2DView(origin=f"{entity}/{m}/real", name=f"{m}: real"),
            rrb.Spatial2DView(origin=f"{entity}/{m}/predicted", name=f"{m}: imagined"),
            rrb.TimeSeriesView(origin=f"{entity}/{m}/error", name=f"{m}: mean abs error"),
        )
        for m in models
    ]
    return rrb.Blueprint(rrb.Vertical(*rows))
