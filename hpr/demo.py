"""The demo: refine-then-validate on hpr's built-in sample, from nothing.

:func:`run_demo` makes the built-in sample (a small benchmark of one bundled YCB
object: a few grasps held through short trajectories, :mod:`hpr.bench.make`), then
runs :func:`hpr.pipeline.run_dataset` on it with the paper's noise protocol and the
``physical`` refiner preset, a rerun recording per grasp, and prints the summary
table. Both steps resume: a second call with the same folder reuses the sample and
skips finished grasps.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from hpr.errors import HprError


@dataclass
class DemoConfig:
    """What the demo makes and runs.

    Attributes
    ----------
    object_name : str
        Bundled YCB object of the sample (a small, cheap-to-decompose one).
    grasps : int
        Grasps in the sample.
    frames : int
        Frames per grasp (30 fps).
    epochs : int
        Refinement epochs: 100, a third of the paper's 300, so the demo ends within
        10 minutes on a 2-core CPU (``hpr run`` uses 300).
    seed : int
        Seed of the sample and of the run.
    workers : int
        Grasps refined at once.
    preset : str
        Refiner preset (:data:`hpr.refine.config.PRESETS`): hpr's default
        (:data:`hpr.refine.config.DEFAULT_PRESET`, ``"contact"``), whose learned forces
        carry the object, so the demo's comparison of learned and simulated forces has
        forces to compare (at the paper's settings the learned forces collapse to about
        zero on every benchmark object; ``reports/refine_quality.md``).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "grasps": "[1, inf)",
        "frames": "[2, inf)",
        "workers": "[1, 1024]",
        "seed": "[0, 4294967295]",
        "epochs": "[0, 1000000]",
    }

    object_name: str = "013_apple"
    grasps: int = 2
    frames: int = 60
    epochs: int = 100
    seed: int = 0
    workers: int = 1
    preset: str = "contact"  # DEFAULT_PRESET (not imported: that loads torch; a test checks)


@dataclass
class DemoOutputs:
    """Where the demo left its files."""

    out_dir: Path
    sample_dir: Path
    run_dir: Path
    report: Path
    summary: Path
    plots: list[Path]
    recordings: list[Path]
    scenes: list[Path]
    table: object
    #: ``(grasp, error)`` of every grasp that failed.
    failed: list[tuple[str, str]] = dataclasses.field(default_factory=list)


def make_sample(sample_dir: str | Path, config: DemoConfig | None = None, *, progress: bool = True) -> Path:
    """The built-in sample data set in ``sample_dir`` (made once, then reused)."""
    from hpr.bench.make import BenchConfig, make_benchmark
    from hpr.data.contactpose import DATASET_META_FILE
    from hpr.objects.ycb import builtin_object

    cfg = config or DemoConfig()
    sample_dir = Path(sample_dir)
    if (sample_dir / "bench_summary.csv").is_file() and (sample_dir / DATASET_META_FILE).is_file():
        return sample_dir
    bench = BenchConfig(grasps_per_object=cfg.grasps, frames=cfg.frames, seed=cfg.seed)
    make_benchmark([builtin_object(cfg.object_name)], sample_dir, bench, overwrite=True, progress=progress)
    return sample_dir


def run_demo(
    out_dir: str | Path = "demo_output", config: DemoConfig | None = None, *, progress: bool = True
) -> DemoOutputs:
    """Make the sample, refine and validate every grasp, write reports and recordings.

    Parameters
    ----------
    out_dir : str or Path
        Folder for everything: ``sample_data/`` (the data set) and ``run/`` (the
        pipeline's outputs: ``report.csv``, ``summary.csv``, ``plots/``, and per grasp
        ``scene.xml`` and ``recording.rrd``).
    config : DemoConfig, optional
    progress : bool
        Progress bars.
    """
    from hpr.bench.trajectory import min_frames
    from hpr.config import check_ranges
    from hpr.io import check_output_dir
    from hpr.pipeline.runner import RunConfig, run_dataset
    from hpr.refine.config import preset_config

    cfg = config or DemoConfig()
    # Cheap checks first: the sample takes a minute to make.
    check_ranges(cfg)
    if cfg.frames < min_frames():
        raise HprError(f"frames must be at least {min_frames()}, not {cfg.frames}")
    out = check_output_dir(out_dir)
    refine = preset_config(cfg.preset)
    sample = make_sample(out / "sample_data", cfg, progress=progress)
    refine = dataclasses.replace(refine, schedule=dataclasses.replace(refine.schedule, epochs=cfg.epochs))
    run_cfg = RunConfig(
        noise="paper", seed=cfg.seed, record=True, workers=cfg.workers, progress=progress, refine=refine
    )
    summary = run_dataset(sample, out / "run", run_cfg)
    run_dir = Path(summary.out_dir)
    return DemoOutputs(
        out_dir=out,
        sample_dir=sample,
        run_dir=run_dir,
        report=Path(summary.files["report"]),
        summary=Path(summary.files["summary"]),
        plots=sorted((run_dir / "plots").glob("*.png")),
        recordings=sorted(run_dir.glob("*/recording.rrd")),
        scenes=sorted(run_dir.glob("*/scene.xml")),
        table=summary.table,
        failed=[(row["grasp"], row.get("error", "")) for row in summary.rows if row.get("status") != "ok"],
    )
