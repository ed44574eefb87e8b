"""``hpr bench make``: a ContactPose-like benchmark with physically valid ground truth.

For each object (a mesh in metres, with its mass):

1. **Grasps** (:mod:`hpr.bench.synthesis`): candidates whose thumb and at least two other
   fingers touch, with at most 2 mm of penetration either way (exact distances), the
   finger pose in the 15-D PCA space.
2. **Static hold** in MuJoCo (:func:`validation.replay.static_hold_test`: hand frozen at
   frame 0, object released at rest, 1 s under gravity): the grasp is kept only if the
   object's centre of mass moves at most ``max_static_displacement`` and it turns at
   most ``max_static_rotation_deg``.
3. **Trajectory** (:mod:`hpr.bench.trajectory`): a smooth minimum-jerk 6-DoF path of
   the object's centre of mass (30 fps, Y up, gravity along -y, peak speed 0.3 to
   1 m/s, peak acceleration up to 5 m/s^2, rotations up to 50 degrees from upright),
   with the hand rigidly attached. The pair is kept only if MuJoCo's replay
   (:func:`validation.replay.replay`, hand driven along the poses, object free) holds
   the object within ``max_drift`` and ``max_rotation_drift_deg`` of the trajectory for
   every frame; otherwise up to ``trajectory_tries`` other trajectories are drawn.
4. **Ground truth** (:mod:`hpr.bench.ground_truth`): the contact map per object vertex
   as a simulated thermal capture of the true hand behind the stored one
   (:mod:`hpr.bench.true_hand`, :mod:`hpr.bench.contact_gt`), stored as ContactPose stores its captures (0 where
   unobserved, read back through ContactPose's ``texture_proc``); the hand's net force on the object per
   frame from the replay (impulse-averaged contact force, ``ReplayResult.hand_force_impulse``;
   the summary reports its RMS difference from Newton's ``m (a - g)`` along the planned
   trajectory), the 21 joints per frame from the hand layer. Grasps alternate between
   the two top classes of Feix et al.'s GRASP taxonomy, power (palm opposition) first,
   then precision (pad opposition), where the round found both (:func:`next_grasp`).
5. **Output** in the ContactPose layout (:func:`hpr.data.contactpose.write_contactpose_grasp`),
   one session ``full{k}_{intent}`` per grasp index ``k``, so the same reader loads it;
   ``hpr_dataset.json`` (hand model, object masses, generator version, seed and
   configuration); ``bench_summary.csv`` (one row per grasp written) and
   ``bench_objects.csv`` (per object: what was tried and why candidates were dropped).
   Lengths in the CSV files are millimetres, with the unit in the column name.

Everything random is drawn from one stream per object, seeded by a hash of the seed
and the object's name, so an object's grasps do not depend on which other objects are
made, and the same seed gives the same files (no timings are written). Objects that
end with fewer than ``grasps_per_object`` grasps are listed in an :class:`HprError`
after everything found has been written.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from hpr.bench.contact_gt import ContactMapParams
from hpr.bench.grasp import Grasp, GraspConfig
from hpr.bench.ground_truth import grasp_contact_capture, grasp_sequence
from hpr.bench.preshapes import PRESHAPES
from hpr.bench.synthesis import GraspSynthesizer
from hpr.bench.trajectory import TrajectoryConfig, check_trajectory_limits, make_trajectory, min_frames
from hpr.bench.true_hand import TrueHandParams
from hpr.errors import HprError, SomeItemsFailed
from validation.replay import ReplayConfig, replay, static_hold_test
from validation.scene import SceneConfig, build_scene

GENERATOR_NAME = "hpr bench make"
GENERATOR_VERSION = "hpr-bench/3"  # 3: wrapped grasps, power and precision in turn, thermal capture of a true hand
BENCH_SUMMARY_CSV = "bench_summary.csv"
OBJECTS_CSV = "bench_objects.csv"

#: YCB scans are z-up; the paper's world is y-up: the object starts rotated so that
#: its z axis points along world +y (a rotation of -90 degrees about x).
Z_UP_TO_Y_UP = np.array([-np.pi / 2.0, 0.0, 0.0])


@dataclass
class BenchConfig:
    """Parameters of ``hpr bench make`` (SI units).

    Attributes
    ----------
    grasps_per_object : int
        K grasps (each with its own trajectory) per object.
    frames : int
        T frames per sequence.
    seed : int
        Seed of everything random (one stream per object, module docstring).
    hand : str
        ``"builtin"`` or a folder with MANO files.
    rounds : int
        Grasp-synthesis rounds per object before giving up.
    trajectory_tries : int
        Trajectories tried per grasp that holds statically.
    max_static_displacement : float
        Largest centre-of-mass displacement in the static hold test, metres.
    max_static_rotation_deg : float
        Largest rotation in the static hold test, degrees.
    max_drift : float
        Largest distance between the simulated and planned centre of mass over the
        trajectory, metres (tighter than DexGraspBench's 5 cm failure threshold: the
        planned trajectory is the ground truth, the force comes from the simulation,
        and the two must describe the same motion).
    max_rotation_drift_deg : float
        Largest angle between simulated and planned orientation, degrees.
    intent : str
        ContactPose intent word in the session folder names.
    threads : int
        torch threads while generating (restored afterwards). The batches are small,
        so one thread loses little and does not fight other processes on a shared
        machine; results are bit-identical only for the same thread count.
    sdf_cell, sdf_band : float
        Node spacing and padding of each object's signed distance grid, metres (the
        defaults are :class:`~hpr.geometry.sdf.ObjectSDF`'s, so grids cached by other
        stages are reused).
    grasp, trajectory, scene, replay, contact, true_hand
        Configurations of the stages (their own documented defaults). The replay's
        ``hold_translation`` / ``hold_rotation`` are set from ``max_drift`` /
        ``max_rotation_drift_deg``.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "grasps_per_object": "[1, inf)",
        "frames": "[2, inf)",
        "rounds": "[1, inf)",
        "trajectory_tries": "[1, inf)",
        "threads": "[1, 1024]",
        "seed": "[0, 4294967295]",
        "sdf_cell": "(0, inf)",
    }

    grasps_per_object: int = 2
    frames: int = 120
    seed: int = 0
    hand: str = "builtin"
    rounds: int = 4
    trajectory_tries: int = 3
    max_static_displacement: float = 0.005
    max_static_rotation_deg: float = 5.0
    max_drift: float = 0.01
    max_rotation_drift_deg: float = 10.0
    intent: str = "use"
    threads: int = 1
    sdf_cell: float = 0.0015
    sdf_band: float = 0.02
    grasp: GraspConfig = field(default_factory=GraspConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    contact: ContactMapParams = field(default_factory=ContactMapParams)
    true_hand: TrueHandParams = field(default_factory=TrueHandParams)

    def validate(self) -> None:
        from hpr.config import check_ranges

        check_ranges(self)
        if self.frames < min_frames(self.trajectory):
            raise HprError(
                f"frames must be at least {min_frames(self.trajectory)} "
                f"(a rest of {self.trajectory.initial_rest} s and one "
                f"{self.trajectory.min_segment_duration} s segment at {self.trajectory.fps} fps), not {self.frames}"
            )
        if not self.intent.isalpha():
            raise HprError(
                f"intent must be a single word of letters (ContactPose's 'use'/'handoff'), not {self.intent!r}"
            )
        if self.max_drift <= 0 or self.max_static_displacement <= 0:
            raise HprError("max_drift and max_static_displacement must be positive")


@dataclass
class MadeGrasp:
    """One written grasp: a row of ``bench_summary.csv`` (lengths in mm)."""

    object_name: str
    participant: int
    strategy: str
    fingers: str
    num_fingers: int
    hand_penetration_mm: float
    object_penetration_mm: float
    static_displacement_mm: float
    static_rotation_deg: float
    max_drift_mm: float
    max_rotation_drift_deg: float
    peak_speed_m_s: float
    peak_accel_m_s2: float
    peak_angular_speed_rad_s: float
    force_rms_N: float
    newton_residual_rms_N: float
    trajectory_tries: int
    path: str


@dataclass
class ObjectReport:
    """Per object: a row of ``bench_objects.csv``.

    Attributes
    ----------
    object_name : str
    mass_kg : float
    grasps_written : int
    rounds : int
        Synthesis rounds run.
    candidates_polished : int
        Candidates that reached the exact check.
    geometric_accepted : int
        ... and passed it (contacts, penetration).
    not_distinct : int
        Accepted candidates skipped as too close to a grasp already kept.
    static_failed : int
        Accepted candidates dropped by the static hold test.
    trajectory_failed : int
        Grasps that held statically but dropped on every trajectory tried.
    """

    object_name: str
    mass_kg: float
    grasps_written: int = 0
    rounds: int = 0
    candidates_polished: int = 0
    geometric_accepted: int = 0
    not_distinct: int = 0
    static_failed: int = 0
    trajectory_failed: int = 0


@dataclass
class BenchResult:
    """What :func:`make_benchmark` made.

    Attributes
    ----------
    grasps : list of MadeGrasp
    objects : list of ObjectReport
    out_dir : Path
    grasps_per_object : int
        Asked for.
    wall_seconds : float
    """

    grasps: list
    objects: list
    out_dir: Path
    grasps_per_object: int
    wall_seconds: float = 0.0

    @property
    def incomplete(self) -> list:
        """Objects with fewer grasps than asked for."""
        return [o for o in self.objects if o.grasps_written < self.grasps_per_object]


def object_seed(seed: int, name: str) -> int:
    """A per-object seed independent of the order objects are processed in."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def hand_model_label(hand: str) -> str:
    """``"builtin"`` or ``"mano"``: what the data set's metadata records."""
    return "builtin" if str(hand) == "builtin" else "mano"


def _prepare_output(out: Path, overwrite: bool) -> None:
    from hpr.data.contactpose import DATASET_META_FILE, GRASPS_SUBDIR, MODELS_SUBDIR
    from hpr.io import check_output_dir

    check_output_dir(out, what="data-set folder")
    ours = [
        out / GRASPS_SUBDIR,
        out / MODELS_SUBDIR,
        out / DATASET_META_FILE,
        out / BENCH_SUMMARY_CSV,
        out / OBJECTS_CSV,
    ]
    present = [p for p in ours if p.exists()]
    if present and not overwrite:
        raise HprError(f"{out} already holds a data set ({present[0].name}); choose another --out or pass --overwrite")
    for p in present:
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()
    out.mkdir(parents=True, exist_ok=True)


def make_benchmark(
    objects,
    out_dir: str | Path,
    config: BenchConfig | None = None,
    *,
    model=None,
    overwrite: bool = False,
    progress: bool = False,
    log=None,
) -> BenchResult:
    """Generate the benchmark; see the module docstring.

    Parameters
    ----------
    objects : list of ObjectMesh
        In their own frames, metres, with masses; names become the object folder names.
    out_dir : str or Path
        Data-set root to write (ContactPose's ``data/`` layout).
    config : BenchConfig, optional
    model : HandModel, optional
        The hand; default ``load_hand_model(config.hand)``.
    overwrite : bool
        Replace a data set already in ``out_dir`` (only the files this command writes).
    progress : bool
        Show a progress bar over objects.
    log : callable, optional
        Called with one line of text per grasp written or object finished.

    Returns
    -------
    BenchResult

    Raises
    ------
    HprError
        Bad configuration or output folder; or, after writing everything found, when
        some objects got fewer than ``grasps_per_object`` grasps (named with counts).
    """
    import torch

    from hpr.hand import load_hand_model

    cfg = config or BenchConfig()
    cfg.validate()
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise HprError(f"object names must be unique, got {names}")
    out = Path(out_dir)
    _prepare_output(out, overwrite)
    model = model if model is not None else load_hand_model(cfg.hand)
    label = hand_model_label(cfg.hand)
    replay_cfg = _replay_config(cfg)
    synth = GraspSynthesizer(model, cfg.grasp)
    say = log or (lambda _line: None)
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.threads)))
    try:
        return _make(objects, out, cfg, model, label, replay_cfg, synth, say, progress)
    finally:
        torch.set_num_threads(threads)


def _make(objects, out, cfg, model, label, replay_cfg, synth, say, progress) -> BenchResult:
    import pandas as pd
    from tqdm.auto import tqdm

    from hpr.data.contactpose import update_dataset_metadata, write_contactpose_grasp
    from hpr.geometry.sdf import ObjectSDF
    from hpr.io import write_csv_atomic

    made: list[MadeGrasp] = []
    reports: list[ObjectReport] = []
    start = time.perf_counter()
    for obj in tqdm(objects, desc="objects", disable=not progress):
        rng = np.random.default_rng(object_seed(cfg.seed, obj.name))
        sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces, cell=cfg.sdf_cell, band=cfg.sdf_band)
        report = ObjectReport(object_name=obj.name, mass_kg=float(obj.mass))
        kept: list[Grasp] = []
        for _ in range(cfg.rounds):
            if len(kept) >= cfg.grasps_per_object:
                break
            report.rounds += 1
            stats: dict = {}
            candidates = synth.synthesize(obj, sdf, rng, stats=stats)
            report.candidates_polished += stats.get("polished", 0)
            pending = [g for g in candidates if g.accepted]
            while pending and len(kept) < cfg.grasps_per_object:
                grasp = pending.pop(next_grasp(pending, len(kept)))
                report.geometric_accepted += 1
                if not all(grasp.is_distinct_from(k, cfg.grasp) for k in kept):
                    report.not_distinct += 1
                    continue
                participant = len(kept) + 1
                name = f"full{participant}_{cfg.intent}_{obj.name}"
                trial = _try_grasp(obj, model, grasp, rng, cfg, replay_cfg, name, label)
                if trial.status == "static":
                    report.static_failed += 1
                    continue
                if trial.status == "trajectory":
                    report.trajectory_failed += 1
                    continue
                capture = grasp_contact_capture(
                    obj, model, grasp, np.random.default_rng(object_seed(cfg.seed, f"{name}/contact")),
                    sdf=sdf, params=cfg.contact, true_hand=cfg.true_hand,
                )  # fmt: skip
                seq = trial.sequence.replace(gt_hand_force=trial.replay.hand_force_impulse)
                path = write_contactpose_grasp(
                    out, participant, cfg.intent, obj.name, seq, model,
                    hand_model_name=label, update_metadata=False, contact_capture=capture,
                )  # fmt: skip
                made.append(_summary_row(obj, grasp, participant, trial, Path(path).relative_to(out)))
                kept.append(grasp)
                report.grasps_written += 1
                say(
                    f"{obj.name}: grasp {participant} ({grasp.strategy}, {made[-1].fingers}) held; "
                    f"drift {made[-1].max_drift_mm:.1f} mm, {made[-1].max_rotation_drift_deg:.1f} deg"
                )
        reports.append(report)
        say(
            f"{obj.name}: {report.grasps_written}/{cfg.grasps_per_object} grasps "
            f"({time.perf_counter() - start:.0f} s so far)"
        )

    update_dataset_metadata(
        out,
        {
            "hand_model": label,
            "ncomps": 15,
            "fps": float(cfg.trajectory.fps),
            "gravity": [0.0, -9.8, 0.0],
            "contact_encoding": "contactpose",
            "object_masses": {o.name: float(o.mass) for o in objects},
            "generator": {
                "name": GENERATOR_NAME,
                "version": GENERATOR_VERSION,
                "seed": int(cfg.seed),
                "hand": str(cfg.hand),
                "config": _jsonable(asdict(cfg)),
            },
        },
    )
    write_csv_atomic(out / BENCH_SUMMARY_CSV, pd.DataFrame([asdict(m) for m in made], columns=_columns(MadeGrasp)))
    write_csv_atomic(out / OBJECTS_CSV, pd.DataFrame([asdict(r) for r in reports], columns=_columns(ObjectReport)))
    result = BenchResult(made, reports, out, cfg.grasps_per_object, time.perf_counter() - start)
    short = result.incomplete
    if short:
        detail = "; ".join(
            f"{r.object_name}: {r.grasps_written} of {cfg.grasps_per_object} "
            f"({r.geometric_accepted} geometric candidates, {r.static_failed} failed the static hold, "
            f"{r.trajectory_failed} dropped on every trajectory)"
            for r in short
        )
        raise SomeItemsFailed(f"benchmark incomplete: {detail}; wrote {len(made)} grasps to {out} (see {OBJECTS_CSV})")
    return result


#: Feix et al.'s top-level classes of the GRASP taxonomy (IEEE THMS 46(1), 2016), by
#: how a pre-shape is placed: palm opposition (power) or pad opposition (precision).
GRASP_CLASSES = {"palm": "power", "pinch": "precision"}


def next_grasp(pending: list[Grasp], index: int) -> int:
    """Position in ``pending`` (rank order) of the grasp to try as an object's grasp
    number ``index`` (from 0): power grasps (palm placements) at even indices and
    precision grasps (pinches) at odd ones, the best-scored of the wanted class, else
    the best-scored of any."""
    wanted = "power" if index % 2 == 0 else "precision"
    for i, grasp in enumerate(pending):
        if GRASP_CLASSES[PRESHAPES[grasp.strategy].placement] == wanted:
            return i
    return 0


@dataclass
class _Trial:
    """What MuJoCo said about one grasp: ``status`` "static" (dropped in the hold test),
    "trajectory" (dropped on every trajectory tried) or "held", with the kept pair."""

    status: str
    sequence: object = None
    hold: object = None
    replay: object = None
    trajectory: object = None
    tries: int = 0


def _try_grasp(obj, model, grasp, rng, cfg: BenchConfig, replay_cfg, name, label) -> _Trial:
    """Static hold, then up to ``trajectory_tries`` trajectories."""

    def draw():
        traj = make_trajectory(
            cfg.frames,
            seed=int(rng.integers(2**31)),
            config=cfg.trajectory,
            pivot=obj.center_of_mass,
            start_rotvec=Z_UP_TO_Y_UP,
        )
        return traj, grasp_sequence(obj, model, grasp, traj, name=name, fps=cfg.trajectory.fps, hand_label=label)

    traj, seq = draw()
    # Every trajectory starts from the same pose at rest, so one scene serves them all.
    scene = build_scene(seq, model, cfg.scene)
    hold = static_hold_test(scene, seq, replay_cfg)
    if not (
        hold.displacement <= cfg.max_static_displacement and math.degrees(hold.rotation) <= cfg.max_static_rotation_deg
    ):
        return _Trial("static", hold=hold)
    for attempt in range(1, cfg.trajectory_tries + 1):
        if attempt > 1:
            traj, seq = draw()
        result = replay(scene, seq, replay_cfg)
        if result.held:
            return _Trial("held", seq, hold, result, traj, attempt)
    return _Trial("trajectory", hold=hold)


def _summary_row(obj, grasp: Grasp, participant: int, trial: _Trial, path: Path) -> MadeGrasp:
    traj, result, hold = trial.trajectory, trial.replay, trial.hold
    limits = check_trajectory_limits(traj.rotvec, traj.transl, traj.fps, pivot=obj.center_of_mass)
    force = result.hand_force_impulse
    newton = obj.mass * (traj.acceleration - np.asarray(trial.sequence.gravity))
    return MadeGrasp(
        object_name=obj.name,
        participant=participant,
        strategy=grasp.strategy,
        fingers="+".join(grasp.fingers_in_contact),
        num_fingers=len(grasp.fingers_in_contact),
        hand_penetration_mm=round(1e3 * grasp.hand_penetration, 3),
        object_penetration_mm=round(1e3 * grasp.object_penetration, 3),
        static_displacement_mm=round(1e3 * hold.displacement, 3),
        static_rotation_deg=round(math.degrees(hold.rotation), 3),
        max_drift_mm=round(1e3 * float(result.translation_drift.max()), 3),
        max_rotation_drift_deg=round(math.degrees(float(result.rotation_drift.max())), 3),
        peak_speed_m_s=round(float(limits.peak_speed), 4),
        peak_accel_m_s2=round(float(limits.peak_acceleration), 4),
        peak_angular_speed_rad_s=round(float(limits.peak_angular_speed), 4),
        force_rms_N=round(float(np.sqrt((force**2).sum(1).mean())), 4),
        newton_residual_rms_N=round(float(np.sqrt(((force - newton) ** 2).sum(1).mean())), 4),
        trajectory_tries=trial.tries,
        path=str(path),
    )


def _replay_config(cfg: BenchConfig) -> ReplayConfig:
    from dataclasses import replace

    return replace(
        cfg.replay, hold_translation=float(cfg.max_drift), hold_rotation=math.radians(cfg.max_rotation_drift_deg)
    )


def _columns(cls) -> list[str]:
    from dataclasses import fields

    return [f.name for f in fields(cls)]


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value
