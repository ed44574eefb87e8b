"""Refine-then-validate over a data set: per-grasp jobs, resumable runs, reports.

:func:`run_dataset` refines every selected grasp of a ContactPose-layout data set,
validates the initial and the refined poses in MuJoCo, and writes::

    DIR/run.json                     the configuration of the run
    DIR/report.csv                   one row per grasp (status, error, metrics)
    DIR/summary.csv                  Initial / Refined table (paper's Table 1 + more)
    DIR/plots/*.png                  Fig. 3-like histograms, held rate, force agreement
    DIR/<grasp>/refinement/          the refinement result (result.npz, summary.json)
    DIR/<grasp>/scene.xml            MuJoCo scene of the refined grasp
    DIR/<grasp>/per_frame.csv        its per-frame validation table
    DIR/<grasp>/initial/             the same two files for the initial poses
    DIR/<grasp>/other_attempt/       the refinement not kept, with its two files, where
                                     MuJoCo dropped the first (``RefineConfig.retry``)
    DIR/<grasp>/validation.csv       the two validation rows (initial, refined)
    DIR/<grasp>/before_after.png     a Fig. 2-like picture
    DIR/<grasp>/recording.rrd        rerun recording (``record = true``)
    DIR/<grasp>/done.json            completion marker: the grasp's report row
    DIR/<grasp>/error.json           a failed attempt: the error and its traceback

Resuming: a grasp whose ``done.json`` exists is skipped; ``done.json`` is written
last, atomically, by the process that did the work, so a kill at any moment leaves
the grasp either done or to be redone (its folder is cleared first). Every file is
written atomically (:mod:`hpr.io`). A grasp that raises is recorded (report row with
``status = "failed"`` and the error) and does not stop the run; a rerun retries it.

Reproducibility: each grasp's seeds come from the run seed and the grasp's name
(:func:`grasp_seed`; the noise draws from ``[seed, crc32(name)]``,
:mod:`hpr.data.noise`), never from the order of execution, so serial, process-pool
and Ray runs give the same numbers (up to floating-point summation order when torch
uses a different number of threads).
"""

from __future__ import annotations

import json
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from hpr.config import check_ranges, to_dict
from hpr.data.noise import NoiseParams
from hpr.errors import HprError
from hpr.io import LOCK_FILE, check_output_dir, locked_dir, write_json_atomic
from hpr.pipeline.grasps import ERROR_JSON, grasp_dir_name, read_marker
from hpr.record import RECORDING_NAME, RecordConfig
from hpr.refine.config import RefineConfig, default_config, retry_config
from validation.validate import ValidateConfig

RUN_FORMAT = "hpr-run/1"
RUN_JSON = "run.json"
REFINEMENT_DIR = "refinement"
INITIAL_DIR = "initial"
#: Where a grasp's other refinement goes when ``RefineConfig.retry`` made a second one.
OTHER_ATTEMPT_DIR = "other_attempt"
PICTURE_NAME = "before_after.png"
GRASP_VALIDATION_CSV = "validation.csv"

#: Settings that change how a run executes but not its numbers; a resumed run may
#: change them freely.
EXECUTION_KEYS = ("engine", "workers", "address", "torch_threads", "progress", "grasps", "limit", "retry_failed")


@dataclass
class RunConfig:
    """Everything ``hpr run`` can be told (``--config`` TOML, ``--set key=value``).

    Attributes
    ----------
    refine : RefineConfig
        The refiner's settings (paper defaults; tables ``[refine.schedule]`` ...).
    validate : validation.validate.ValidateConfig
        The validator's settings (``[validate.scene]``, ``[validate.replay]``, ...).
    recording : RecordConfig
        What a recording holds (used with ``record = true``).
    noise : {"none", "paper", "jitter", "calibrated", "estimator"}
        Noise protocol applied to each grasp before refining (:mod:`hpr.data.noise`;
        hpr: ``paper``, the paper's evaluation).
    noise_params : NoiseParams
    seed : int
        Run seed: noise draws and each grasp's refinement seed derive from it and the
        grasp name (:func:`grasp_seed`).
    engine : {"local", "ray"}
        ``local``: this machine, a process pool of ``workers`` processes (in-process
        when ``workers`` is 1); ``ray``: one Ray task per grasp.
    workers : int
        Grasps processed at once.
    address : str
        Ray cluster to join (``ray.init(address=...)``); empty: start a local one.
    torch_threads : int
        Torch threads per worker; 0: the CPU count divided by ``workers`` (at least
        1), so N workers do not oversubscribe the cores.
    device : str
        Refiner device: ``"cpu"``, ``"cuda"``, or ``"auto"`` (hpr's default: CUDA
        where torch sees a GPU, else the CPU). Numbers are reproducible per device.
    hand_model : str
        Hand model for every grasp (``"builtin"``, MANO ``.pkl`` or folder, ``.npz``);
        empty: what the data set's ``hpr_dataset.json`` names.
    models_dir : str
        Object models folder; empty: the data set's ``object_models/``.
    one_handed_only : bool
        Keep only right-hand-only grasps (the paper's and ContactOpt's selection).
    grasps : tuple of str
        Grasp names to process (``full28_use_bowl``); empty: all.
    limit : int
        Process at most this many grasps (after ``grasps``); 0: no limit.
    validate_initial : bool
        Also validate the initial poses (for the Initial row of held rate and force
        agreement).
    record : bool
        Write a rerun recording per grasp.
    picture : bool
        Draw the before/after picture per grasp.
    plots : bool
        Draw the run's plots.
    retry_failed : bool
        On a rerun, retry grasps that failed before (False: keep their error rows).
    progress : bool
        Show progress bars (grasps; epochs too when running in-process).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "workers": "[1, 1024]",
        "torch_threads": "[0, 1024]",
        "seed": "[0, 4294967295]",
        "limit": "[0, 1000000000]",
    }

    refine: RefineConfig = field(default_factory=default_config)
    validate: ValidateConfig = field(default_factory=ValidateConfig)
    recording: RecordConfig = field(default_factory=RecordConfig)
    noise: Literal["none", "paper", "jitter", "calibrated", "estimator"] = "paper"
    noise_params: NoiseParams = field(default_factory=NoiseParams)
    seed: int = 0
    engine: Literal["local", "ray"] = "local"
    workers: int = 1
    address: str = ""
    torch_threads: int = 0
    device: str = "auto"
    hand_model: str = ""
    models_dir: str = ""
    one_handed_only: bool = True
    grasps: tuple[str, ...] = ()
    limit: int = 0
    validate_initial: bool = True
    record: bool = False
    picture: bool = True
    plots: bool = True
    retry_failed: bool = True
    progress: bool = True


@dataclass
class RunSummary:
    """What :func:`run_dataset` did.

    Attributes
    ----------
    out_dir : Path
    rows : list of dict
        One report row per selected grasp, in data-set order.
    table : pandas.DataFrame
        The summary table (rows ``Initial`` and ``Refined``).
    processed, skipped, failed : list of str
        Grasps processed in this call, skipped because already done, and failed
        (in this call or, without ``retry_failed``, before).
    files : dict of str -> Path
        ``report``, ``summary`` and each plot.
    wall_s : float
    """

    out_dir: Path
    rows: list[dict[str, Any]]
    table: Any
    processed: list[str]
    skipped: list[str]
    failed: list[str]
    files: dict[str, Path]
    wall_s: float


# ------------------------------------------------------------------ seeds, names
def grasp_seed(run_seed: int, name: str) -> int:
    """The refinement seed of one grasp: a 31-bit hash of (run seed, grasp name).

    Independent of execution order and of the other grasps, so any engine and any
    subset of a data set give each grasp the same seed.
    """
    state = np.random.SeedSequence([int(run_seed), zlib.crc32(name.encode("utf-8"))]).generate_state(1)[0]
    return int(state) & 0x7FFFFFFF


def config_fingerprint(config: RunConfig) -> dict[str, Any]:
    """The part of the configuration that decides a grasp's numbers (JSON-able)."""
    data = to_dict(config)
    for key in EXECUTION_KEYS:
        data.pop(key, None)
    return json.loads(json.dumps(data, default=str))


# --------------------------------------------------------------------- selection
def select_grasps(dataset_dir: str | Path, config: RunConfig) -> list:
    """The grasps a run processes: the data set's (one-handed) grasps, filtered by
    ``config.grasps`` and cut to ``config.limit``.

    Returns
    -------
    list of hpr.data.loading.GraspRef

    Raises
    ------
    HprError
        The data set has no grasps, or ``config.grasps`` names unknown ones.
    """
    from hpr.data.loading import iter_dataset

    refs = iter_dataset(dataset_dir, one_handed_only=config.one_handed_only)
    if not refs:
        raise HprError(f"data set {dataset_dir} holds no {'one-handed ' if config.one_handed_only else ''}grasps")
    if config.grasps:
        by_name = {r.name: r for r in refs}
        unknown = [g for g in config.grasps if g not in by_name]
        if unknown:
            raise HprError(
                f"data set {dataset_dir} has no grasp(s) {', '.join(unknown)} (names look like {refs[0].name})"
            )
        wanted = set(config.grasps)
        refs = [r for r in refs if r.name in wanted]
    if config.limit < 0:
        raise HprError(f"limit must be >= 0, not {config.limit}")
    if config.limit:
        refs = refs[: config.limit]
    return refs


# ----------------------------------------------------------------- the grasp job
def _device(spec: str) -> str:
    from hpr.refine.setup import resolve_device

    return str(resolve_device(spec))


def load_run_sequence(ref, config: RunConfig):
    """Read a grasp and apply the run's noise (:func:`hpr.data.loading.load_grasp`).

    Returns ``(sequence, hand_model)``: the run's hand model, or the data set's for
    the grasp's side.
    """
    from hpr.data.loading import load_grasp
    from hpr.hand.loading import load_hand_model

    hand = load_hand_model(config.hand_model, "right") if config.hand_model else None
    seq = load_grasp(
        ref,
        hand_model=hand,
        models_dir=config.models_dir or None,
        noise=config.noise,
        seed=config.seed,
        noise_params=config.noise_params,
    )
    if hand is None or hand.side != seq.side:
        hand = load_hand_model(config.hand_model or seq.hand_model, seq.side)
    return seq, hand


def _validate(sequence, hand, config: RunConfig, learned, out_dir: Path):
    from validation.validate import validate_with_config

    return validate_with_config(sequence, hand, config.validate, learned=learned, out_dir=out_dir)


def refused_as_too_deep(result, config: ValidateConfig) -> bool:
    """Whether the validator refused to simulate a sequence because its hand starts
    deeper inside the object than ``replay.max_initial_penetration``."""
    return result.status == "failed" and result.initial_penetration > config.replay.max_initial_penetration


def process_grasp(ref, out_dir: str | Path, config: RunConfig) -> dict[str, Any]:
    """Refine and validate one grasp, writing its outputs into ``out_dir``.

    Parameters
    ----------
    ref : hpr.data.loading.GraspRef
    out_dir : str or Path
        The grasp's own folder (``DIR/<grasp>``), already created and empty.
    config : RunConfig

    Returns
    -------
    dict
        The grasp's report row (without the identity and status columns the runner
        adds): metrics initial and refined, validation of both, timings.
    """
    import pandas as pd

    from hpr.io import write_csv_atomic
    from hpr.refine import refine_and_score
    from hpr.scoring import POSE_CONTACT_STEMS, learned_force_metrics

    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    seed = grasp_seed(config.seed, ref.name)
    device = _device(config.device)
    seq, hand = load_run_sequence(ref, config)
    in_process = config.engine == "local" and config.workers <= 1

    def refine_into(refine_config: RefineConfig, where: Path):
        init, result = refine_and_score(
            seq, refine_config, seed=seed, device=device, hand_model=hand, progress=config.progress and in_process
        )
        if result.interrupted:
            # Ctrl-C inside the refiner: stop the run, and do not mark a half-refined grasp done.
            raise KeyboardInterrupt
        result.save(where / REFINEMENT_DIR)
        return init, result

    clock = time.perf_counter
    init, result = refine_into(config.refine, out_dir)
    refine_s = clock() - t0  # the input's loading included, as in every run before retries
    t = clock()
    val_refined = _validate(result.sequence, hand, config, result, out_dir)
    validate_s = clock() - t
    attempts, kept = 1, 1
    # Simulation in the loop (RefineConfig.retry, retry_too_deep): a second hypothesis
    # where MuJoCo simulated the first and did not hold it, or refused to simulate it as
    # starting too deep; the grasp folder's own files are the kept one's.
    too_deep = refused_as_too_deep(val_refined, config.validate)
    second = retry_config(config.refine, too_deep=too_deep) if too_deep or val_refined.status == "ok" else None
    if second is not None and second != config.refine and not val_refined.held:  # equal: the same result again
        other = out_dir / OTHER_ATTEMPT_DIR
        other.mkdir(exist_ok=True)
        t = clock()
        init2, result2 = refine_into(second, other)
        refine_s += clock() - t
        t = clock()
        val2 = _validate(result2.sequence, hand, config, result2, other)
        validate_s += clock() - t
        attempts = 2
        other_verdict = val_refined if val2.held else val2
        if val2.held:
            _swap_attempts(out_dir, other)
            init, result, val_refined, kept = init2, result2, val2, 2
        # Why the other was not kept, beside its files.
        write_csv_atomic(other / GRASP_VALIDATION_CSV, pd.DataFrame([{"poses": "refined", **other_verdict.to_row()}]))
    t = clock()
    val_initial = _validate(seq, hand, config, None, out_dir / INITIAL_DIR) if config.validate_initial else None

    val_rows = [("initial", val_initial), ("refined", val_refined)]
    write_csv_atomic(
        out_dir / GRASP_VALIDATION_CSV, pd.DataFrame([{"poses": k, **v.to_row()} for k, v in val_rows if v is not None])
    )
    validate_s += clock() - t
    t_validate = clock()

    if config.record:
        from hpr.record import record_grasp

        record_grasp(
            out_dir / RECORDING_NAME,
            sequence_initial=seq,
            refinement=result,
            validation=val_refined,
            hand_model=hand,
            config=config.recording,
        )
    t_record = time.perf_counter()
    if config.picture:
        from hpr.pipeline.figures import before_after_figure

        before_after_figure(
            out_dir / PICTURE_NAME, seq, result, hand, initial_state=init, force_scale=config.recording.force_scale
        )
    t_end = time.perf_counter()

    row: dict[str, Any] = {
        "object_name": seq.object.name,
        "object_mass_kg": float(seq.object.mass),
        "num_frames": seq.num_frames,
        "noise": config.noise,
        "refine_seed": seed,
        "epochs": result.epochs_completed,
        "device": device,
    }
    row.update(
        {f"{stem}_{which}": math.nan for stem in POSE_CONTACT_STEMS for which in ("initial", "refined")}
    )  # the report's columns
    row.update(result.metrics)
    row.update(learned_force_metrics(result))
    finals = result.final_energies()
    row["energy_total_final"] = finals.get("total", math.nan)
    for poses, v in val_rows:
        vrow = v.to_row() if v is not None else {}
        for key, value in vrow.items():
            if key != "name":
                row[f"{poses}_{key}"] = value
    row.update(
        refinements=attempts,
        kept_refinement=kept,
        refine_s=refine_s,
        validate_s=validate_s,
        record_s=t_record - t_validate,
        picture_s=t_end - t_record,
    )
    return row


def _swap_attempts(out_dir: Path, other: Path) -> None:
    """Exchange the refinement and validation files of the grasp folder and ``other``;
    a file only one of them has (a refused hand has no replay) moves to the other."""
    from validation.validate import PER_FRAME_CSV, SCENE_XML

    for name in (REFINEMENT_DIR, PER_FRAME_CSV, SCENE_XML):
        a, b = out_dir / name, other / name
        parked = other / f".{name}.swap"
        if a.exists():
            a.rename(parked)
        if b.exists():
            b.rename(a)
        if parked.exists():
            parked.rename(b)


# ----------------------------------------------------------------------- the run
def _prepare_out_dir(out_dir: Path, config: RunConfig, dataset_dir: Path) -> None:
    """Create the run folder or check that it is this run's (same numbers-deciding config)."""
    marker = out_dir / RUN_JSON
    fingerprint = config_fingerprint(config)
    if marker.is_file():
        try:
            previous = json.loads(marker.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise HprError(f"run folder {out_dir}: {RUN_JSON} is unreadable ({exc})") from None
        old = previous.get("config", {})
        if old != fingerprint:
            diff = _differences(old, fingerprint)
            raise HprError(
                f"run folder {out_dir} holds a run made with other settings ({', '.join(diff[:5])}); "
                "use another --out, or the same settings to resume it"
            )
        return
    if out_dir.exists() and any(p.name != LOCK_FILE for p in out_dir.iterdir()):
        raise HprError(f"output folder {out_dir} is not empty and holds no {RUN_JSON}; choose a new or empty folder")
    from hpr import __version__

    write_json_atomic(
        marker,
        {
            "format": RUN_FORMAT,
            "hpr_version": __version__,
            "dataset": str(dataset_dir),
            "config": fingerprint,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        },
    )


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{prefix}{key}.")
        return out
    return [] if a == b else [f"{prefix.rstrip('.')}: {a!r} -> {b!r}"]


def run_dataset(
    dataset_dir: str | Path,
    out_dir: str | Path,
    config: RunConfig | None = None,
    *,
    job: Callable | None = None,
) -> RunSummary:
    """Refine then validate every selected grasp of a data set (see the module docstring).

    Parameters
    ----------
    dataset_dir : str or Path
        A ContactPose-layout data set (real ContactPose's ``data/`` or ``hpr bench``'s).
    out_dir : str or Path
        The run folder (created; an existing run folder is resumed).
    config : RunConfig, optional
    job : callable, optional
        ``job(ref, grasp_dir, config) -> dict`` instead of :func:`process_grasp`
        (for tests and custom pipelines); must be importable by name for the
        process-pool and Ray engines.

    Returns
    -------
    RunSummary

    Raises
    ------
    HprError
        Bad data set, selection or configuration; a run folder made with other
        settings.
    """
    t0 = time.perf_counter()
    config = config or RunConfig()
    job = job or process_grasp
    check_ranges(config)  # workers >= 1 among them
    if config.engine not in ("local", "ray"):
        raise HprError(f"engine must be 'local' or 'ray', not {config.engine!r}")
    _device(config.device)  # an unknown or absent device fails here, not once per grasp
    retry_config(config.refine)  # a bad retry setting fails now, not at the first drop
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    check_output_dir(out_dir, what="run folder")
    refs = select_grasps(dataset_dir, config)
    with locked_dir(out_dir):
        return _run_locked(dataset_dir, out_dir, refs, config, job, t0)


def _run_locked(dataset_dir: Path, out_dir: Path, refs, config: RunConfig, job, t0: float) -> RunSummary:
    """:func:`run_dataset` once the run folder is locked."""
    from hpr.pipeline.engines import execute
    from hpr.pipeline.report import write_reports

    _prepare_out_dir(out_dir, config, dataset_dir)

    rows: dict[str, dict[str, Any]] = {}
    todo, skipped, failed = [], [], []
    for ref in refs:
        grasp_dir = out_dir / grasp_dir_name(ref.name)
        done = read_marker(grasp_dir)
        if done is not None:
            rows[ref.name] = done
            skipped.append(ref.name)
            continue
        if not config.retry_failed and (grasp_dir / ERROR_JSON).is_file():
            try:
                old = json.loads((grasp_dir / ERROR_JSON).read_text())
                old.pop("traceback", None)
                rows[ref.name] = old
                failed.append(ref.name)
                continue
            except (OSError, json.JSONDecodeError):
                pass
        todo.append(ref)

    order = {r.name: i for i, r in enumerate(refs)}
    last_write = [time.monotonic()]
    processed: list[str] = []

    def ordered() -> list[dict[str, Any]]:
        return [rows[n] for n in sorted(rows, key=order.__getitem__)]

    def on_result(ref, row: dict[str, Any]) -> None:
        rows[ref.name] = row
        processed.append(ref.name)
        if row.get("status") != "ok":
            failed.append(ref.name)
        # Rewrite the report now and then, so a long run shows its progress on disk.
        if time.monotonic() - last_write[0] > 30.0:
            write_reports(out_dir, ordered(), plots=False)
            last_write[0] = time.monotonic()

    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=len(refs), initial=len(refs) - len(todo), desc="grasps", unit="grasp", dynamic_ncols=True)

    def callback(ref, row):
        on_result(ref, row)
        if bar is not None:
            bar.set_postfix_str(f"{ref.name} {row.get('status')}")
            bar.update(1)

    try:
        execute(config, job, todo, out_dir, callback)
    finally:
        if bar is not None:
            bar.close()
        if rows:
            write_reports(out_dir, ordered(), plots=False)
    table, files = write_reports(out_dir, ordered(), plots=config.plots)
    return RunSummary(
        out_dir=out_dir, rows=ordered(), table=table, processed=processed, skipped=skipped,
        failed=failed, files=files, wall_s=time.perf_counter() - t0,
    )  # fmt: skip
