"""What a refinement hands the validator: its learned physics.

:class:`LearnedPhysics` is the protocol :mod:`validation` compares the simulation
against; :class:`hpr.refine.result.RefinementResult` satisfies it, and so does any
object with these attributes (the validator needs nothing else of the refiner).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hpr.data.sequence import Sequence


@runtime_checkable
class LearnedPhysics(Protocol):
    """The learned forces and contact of one refined sequence.

    Attributes
    ----------
    sequence : Sequence
        The refined sequence they belong to (T frames, an object of N vertices).
    hand_force : (T, 3) float array or None
        Net force of the hand on the object per frame, world frame, newtons.
    contact_prob : (T, N) float array or None
        Contact probability of each object vertex per frame, in [0, 1].
    """

    sequence: Sequence
    hand_force: np.ndarray | None
    contact_prob: np.ndarray | None
