"""Where a Rerun recording goes: a spawned viewer, the web viewer, a running viewer, or a file."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

logger = logging.getLogger(__name__)
WEB_PORT = 9090


def open_recording(
    recording_id: str,
    name: str,
    blueprint: rrb.Blueprint,
    save: Path | None = None,
    web: bool = False,
    connect: str | None = None,
    server: str | None = None,
) -> tuple[rr.RecordingStream, str | None]:
    """A new recording sent to one sink; returns it and the gRPC server address (for ``web``)."""
    rec = rr.RecordingStream("vtdata", recording_id=recording_id)
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(save, default_blueprint=blueprint)
    elif web:
        if server is None:
            server = rr.serve_grpc(recording=rec, default_blueprint=blueprint)
            rr.serve_web_viewer(web_port=WEB_PORT, open_browser=False, connect_to=server)
            logger.warning("Rerun web viewer: http://localhost:%d/?url=%s", WEB_PORT, server)
        else:
            rec.connect_grpc(server, default_blueprint=blueprint)
    elif connect is not None:
        rec.connect_grpc(connect, default_blueprint=blueprint)
    else:
        rec.spawn(default_blueprint=blueprint)
    rec.send_recording_name(name)
    return rec, server


def send_properties(rec: rr.RecordingStream, group: str, **values: Any) -> None:
    """Recording properties (shown in the viewer's recording panel)."""
    rec.send_property(group, rr.AnyValues(**values))


def close_recording(rec: rr.RecordingStream, to_file: bool) -> None:
    rec.flush()
    if to_file:
        rec.disconnect()
