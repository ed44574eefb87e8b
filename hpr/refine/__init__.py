"""The refiner: pose refinement with learned, fully differentiable contact forces.

Kumar, Vaidya and Huth, "Physically Plausible Pose Refinement using Fully
Differentiable Forces" (CVPR 2021 workshops), as a library:

- :func:`~hpr.refine.refiner.refine` runs it on a :class:`~hpr.data.sequence.Sequence`;
  :func:`~hpr.refine.refiner.refine_and_score` also scores the input and the output
  (what ``hpr refine``, ``hpr evaluate`` and ``hpr run`` call);
- :class:`~hpr.refine.config.RefineConfig` holds every setting (paper defaults) and
  the named presets;
- :class:`~hpr.refine.result.RefinementResult` is what comes back (save / load).

Modules: ``config`` (settings, presets), ``refiner`` (the optimisation: its set-up,
run and outputs), ``objective`` (a step's kinematics and energy), ``setup`` (batches,
device, seed range), ``energy`` (the energy terms), ``contact`` (object-to-hand
distances and their cache), ``hand_penetration`` (the hand-to-object hinge's cache),
``force_field`` (the force network, contact probability), ``result``.
Its test problem, ``toy_sequence``, is :mod:`hpr.testing`'s; the metric columns of a
result are :mod:`hpr.scoring`'s.
"""

from hpr.refine.config import RefineConfig
from hpr.refine.refiner import Refiner, refine, refine_and_score
from hpr.refine.result import RefinementResult

__all__ = ["RefineConfig", "RefinementResult", "Refiner", "refine", "refine_and_score"]
