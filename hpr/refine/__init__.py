"""The refiner: pose refinement with learned, fully differentiable contact forces.

Kumar, Vaidya and Huth, "Physically Plausible Pose Refinement using Fully
Differentiable Forces" (CVPR 2021 workshops), as a library:

- :func:`~hpr.refine.refiner.refine` runs it on a :class:`~hpr.data.sequence.Sequence`;
- :class:`~hpr.refine.config.RefineConfig` holds every setting (paper defaults);
- :class:`~hpr.refine.result.RefinementResult` is what comes back (save / load).
"""

from hpr.refine.config import RefineConfig
from hpr.refine.refiner import Refiner, refine
from hpr.refine.result import RefinementResult

__all__ = ["RefineConfig", "RefinementResult", "Refiner", "refine"]
