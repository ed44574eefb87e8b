"""Negative controls for validation: the same sequence with the hand moved away.

Issue 5's acceptance asks that ground-truth sequences with the hand moved 3 cm away
from the object are held in at most 5 % of cases: a check that "held" means the hand
holds the object, not that the simulator does. ``hpr validate --set hand_away=0.03``
applies :func:`move_hand_away` to every sequence.
"""

from __future__ import annotations

import numpy as np

from hpr.errors import HprError


def move_hand_away(sequence, hand, distance: float):
    """A copy of ``sequence`` with the hand translated ``distance`` metres away from the object.

    The direction is fixed for the whole sequence, in the object's frame: from the
    object's centre of mass to the centroid of the hand's vertices at frame 0. Each
    frame's hand translation moves by that direction rotated with the object, so the
    hand keeps its pose relative to the object, only further out.

    Parameters
    ----------
    sequence : hpr.data.Sequence
    hand : HandModel
    distance : float
        Metres (3 cm in the acceptance test).

    Returns
    -------
    hpr.data.Sequence
    """
    from hpr.geometry.rotations import axis_angle_to_matrix_np
    from validation.hand_parts import pose_hand

    if distance == 0:
        return sequence
    verts = pose_hand(hand, sequence, np.array([0])).vertices[0]
    rot = axis_angle_to_matrix_np(sequence.object_rotvec)  # (T, 3, 3)
    com0 = rot[0] @ sequence.object.center_of_mass + sequence.object_transl[0]
    direction = verts.mean(axis=0) - com0
    norm = np.linalg.norm(direction)
    if not norm > 1e-9:
        raise HprError(f"sequence '{sequence.name}': the hand is centred on the object; no direction to move it away")
    local = rot[0].T @ (direction / norm)  # in the object's frame
    offsets = distance * np.einsum("tij,j->ti", rot, local)
    meta = dict(sequence.meta)
    meta["hand_moved_away_m"] = float(distance)
    return sequence.replace(hand_transl=sequence.hand_transl + offsets, meta=meta)
