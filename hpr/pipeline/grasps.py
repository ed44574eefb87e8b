"""One grasp's folder in a run: its name, its completion and failure markers, and the
safe execution of a job that every engine runs (:func:`run_grasp`).

``done.json`` holds the grasp's report row and is written last, atomically, by the
process that did the work; ``error.json`` holds a failed attempt's error and traceback.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hpr.errors import HprError
from hpr.io import safe_name, write_json_atomic

DONE_JSON = "done.json"
ERROR_JSON = "error.json"


def grasp_dir_name(name: str) -> str:
    """A grasp's folder name inside the run folder (file-system safe)."""
    return safe_name(name, "grasp")


def _identity(ref) -> dict[str, Any]:
    return {"grasp": ref.name, "participant": ref.participant, "intent": ref.intent, "object": ref.object_name}


#: Metric columns as runs made before hpr adopted ``hpr evaluate``'s names stored them
#: (``mpjpe_initial_mm``), so that resuming such a run still summarises every grasp.
_LEGACY_COLUMNS = {
    f"{metric}_{which}_{unit}": f"{metric}_{unit}_{which}"
    for metric, unit in (("mpjpe", "mm"), ("pr_auc", "pct"), ("roc_auc", "pct"))
    for which in ("initial", "refined")
}


def read_marker(grasp_dir: Path) -> dict[str, Any] | None:
    """The report row stored in a grasp's ``done.json``, or None if not done."""
    path = grasp_dir / DONE_JSON
    if not path.is_file():
        return None
    try:
        row = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None  # cannot happen with atomic writes; redo rather than trust it
    if not isinstance(row, dict) or row.get("status") != "ok":
        return None
    return {_LEGACY_COLUMNS.get(key, key): value for key, value in row.items()}


def run_grasp(job: Callable, ref, run_dir: str | Path, config) -> dict[str, Any]:
    """Run ``job(ref, grasp_dir, config)`` for one grasp and record the outcome.

    Clears the grasp's folder (leftovers of an interrupted attempt), runs the job,
    and writes ``done.json`` (the row, last) or ``error.json`` (the error). This is
    what every engine executes, in the worker, so a grasp finished by a worker stays
    done even if the driver dies before hearing of it.

    Returns
    -------
    dict
        The report row: identity, ``status`` ("ok" or "failed"), ``error``, the job's
        columns, ``total_s`` and ``worker`` (process id).
    """
    grasp_dir = Path(run_dir) / grasp_dir_name(ref.name)
    if grasp_dir.exists():
        shutil.rmtree(grasp_dir)
    grasp_dir.mkdir(parents=True)
    t0 = time.perf_counter()
    try:
        row = job(ref, grasp_dir, config)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # one grasp's failure must not stop the run
        text = str(exc).strip().splitlines()
        message = (
            (text[0] if text else "")
            if isinstance(exc, HprError)
            else f"{type(exc).__name__}: {text[0] if text else ''}"
        )
        return record_failure(ref, run_dir, message, traceback.format_exc(), total_s=time.perf_counter() - t0)
    row = {
        **_identity(ref),
        "status": "ok",
        "error": "",
        **row,
        "total_s": time.perf_counter() - t0,
        "worker": os.getpid(),
    }
    write_json_atomic(grasp_dir / DONE_JSON, row)
    return row


def record_failure(
    ref, run_dir: str | Path, message: str, tb: str = "", *, total_s: float = math.nan
) -> dict[str, Any]:
    """Write a grasp's ``error.json`` and return its failed report row.

    Parameters
    ----------
    ref : GraspRef
    run_dir : str or Path
    message : str
        One line: what went wrong.
    tb : str
        The traceback, kept in ``error.json`` only.
    total_s : float
    """
    row = {**_identity(ref), "status": "failed", "error": message, "total_s": total_s, "worker": os.getpid()}
    write_json_atomic(Path(run_dir) / grasp_dir_name(ref.name) / ERROR_JSON, {**row, "traceback": tb})
    return row
