"""rerun recordings on disk: index one with rerun's reader, find one, open it in the viewer.

The recordings themselves are written by :func:`hpr.record.record_grasp`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from hpr.errors import HprError
from hpr.record import RECORDING_NAME


@dataclass
class EntityRows:
    """Rows of one entity in a recording.

    Attributes
    ----------
    static_rows : int
        Rows logged as static.
    rows : dict of str -> int
        Temporal rows per timeline (``frame``, ``epoch``; rerun also adds
        ``log_time`` to rows logged with ``log``).
    components : set of str
        Component columns seen (e.g. ``"Mesh3D:vertex_positions"``).
    """

    static_rows: int = 0
    rows: dict[str, int] | None = None
    components: set[str] | None = None


def read_recording(path: str | Path) -> dict[str, EntityRows]:
    """Index a recording with rerun's own reader (:class:`rerun.chunk.RrdReader`).

    Parameters
    ----------
    path : str or Path
        An ``.rrd`` file.

    Returns
    -------
    dict of str -> EntityRows
        Keyed by entity path without the leading slash (``"world/object/refined"``).

    Raises
    ------
    HprError
        The file does not exist, cannot be read, or holds no recording.
    """
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise HprError(f"recording {path} does not exist")
    try:
        reader = RrdReader(path)
        if not reader.recordings():
            raise HprError(f"recording {path} holds no rerun recording")
        out: dict[str, EntityRows] = {}
        for chunk in reader.stream():
            entity = chunk.entity_path.lstrip("/")
            item = out.setdefault(entity, EntityRows(rows={}, components=set()))
            names = set(chunk.to_record_batch().schema.names)
            item.components |= {n for n in names if ":" in n}
            if chunk.is_static:
                item.static_rows += chunk.num_rows
            else:
                for timeline in chunk.timeline_names:
                    item.rows[timeline] = item.rows.get(timeline, 0) + chunk.num_rows
    except HprError:
        raise
    except Exception as exc:  # rerun raises plain ValueError/OSError with varying texts
        raise HprError(f"recording {path} is not a readable .rrd file ({exc})") from None
    return out


def resolve_recording(path: str | Path) -> Path:
    """The ``.rrd`` of ``path``: the file itself, or ``recording.rrd`` in a grasp folder."""
    path = Path(path)
    if path.is_dir():
        candidate = path / RECORDING_NAME
        if candidate.is_file():
            return candidate
        found = sorted(path.glob("*.rrd"))
        if len(found) == 1:
            return found[0]
        raise HprError(f"{path} holds no {RECORDING_NAME}; run `hpr run ... --record` to make one")
    if not path.is_file():
        raise HprError(f"recording {path} does not exist")
    if path.suffix != ".rrd":
        raise HprError(f"{path} is not an .rrd recording")
    return path


def rerun_executable() -> list[str]:
    """How to start rerun's CLI: the ``rerun`` script next to this Python, on PATH, or
    ``python -m rerun`` (all come with the rerun-sdk wheel)."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun"]


def viewer_command(path: str | Path, *, web: bool = False, port: int = 9090, grpc_port: int = 9876) -> list[str]:
    """The command line that opens ``path`` (an ``.rrd``) in rerun's viewer.

    Parameters
    ----------
    path : str or Path
    web : bool
        Serve rerun's web viewer on ``http://127.0.0.1:port`` instead of a native window.
    port, grpc_port : int
        Web viewer HTTP port and the gRPC port it streams the recording over (web only).
    """
    cmd = rerun_executable()
    if web:
        cmd += ["--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(port), "--port", str(grpc_port)]
    return cmd + [str(path)]


def show_recording(path: str | Path, web: bool = False, *, port: int = 9090, grpc_port: int = 9876) -> int:
    """Open a recording in rerun's viewer and wait until it is closed (Ctrl-C stops a web one).

    Parameters
    ----------
    path : str or Path
        An ``.rrd`` file or a grasp folder of ``hpr run`` (``RUN_DIR/GRASP``).
    web : bool
        Serve the web viewer on localhost (``http://127.0.0.1:port``) instead of a
        native window (needed where there is no display).
    port, grpc_port : int
        See :func:`viewer_command`.

    Returns
    -------
    int
        The viewer's exit status.
    """
    rrd = resolve_recording(path)
    read_recording(rrd)  # a broken file gets a clear message, not a viewer error
    if (
        not web
        and sys.platform.startswith("linux")
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    ):
        raise HprError("no display here for rerun's native viewer; use --web to serve it in a browser")
    cmd = viewer_command(rrd, web=web, port=port, grpc_port=grpc_port)
    if web:
        print(f"hpr: serving {rrd} at http://127.0.0.1:{port} (Ctrl-C stops)", file=sys.stderr)
    try:
        return subprocess.call(cmd)
    except FileNotFoundError:
        raise HprError("rerun's viewer was not found; install rerun-sdk (pip install rerun-sdk)") from None
    except KeyboardInterrupt:
        return 0
