"""Data-set runs: refine then validate every grasp, with reports, plots and recordings.

- :mod:`hpr.pipeline.runner`   :class:`RunConfig`, :func:`run_dataset`, :func:`process_grasp`
- :mod:`hpr.pipeline.grasps`   one grasp's folder: its name, ``done.json`` / ``error.json``, :func:`run_grasp`
- :mod:`hpr.pipeline.engines`  in-process, process-pool and Ray execution
- :mod:`hpr.pipeline.report`   ``report.csv``, and writing every table and plot
- :mod:`hpr.pipeline.summary`  ``summary.csv``: the Initial / Refined table
- :mod:`hpr.pipeline.plots`    the run's plots (Fig. 3-like histograms, held rate, forces)
- :mod:`hpr.pipeline.figures`  the per-grasp before/after picture (Fig. 2-like)

``hpr run`` is a thin layer over :func:`run_dataset`.
"""

from __future__ import annotations

__all__ = ["RunConfig", "RunSummary", "run_dataset", "process_grasp", "grasp_seed"]


def __getattr__(name: str):
    # Lazy, so that `import hpr.pipeline` does not import torch and MuJoCo.
    if name in __all__:
        from hpr.pipeline import runner

        return getattr(runner, name)
    raise AttributeError(f"module 'hpr.pipeline' has no attribute {name!r}")
