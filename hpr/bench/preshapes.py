"""The grasp types the synthesiser draws from, and the digits they move.

:data:`PRESHAPES` holds the pre-shapes (an open and a closed hand per grasp type, how
it is placed, which digits close; :mod:`hpr.bench.synthesis`, step 1).
:class:`PreShapeTable` is one of them sampled along the closing progress ``t``.
:data:`hpr.hand.model.DIGIT_NAMES` (the five digits, thumb first) is the order of
every per-digit array of :mod:`hpr.bench` (a digit's number is its position in it; 5
is the palm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

# The digits and their native MANO joints: hpr.hand.model's constants (not the rows of
# the (15, 3) finger-joint arrays, which hpr.hand.poses.DIGIT_POSE_ROWS gives).
from hpr.hand.model import DIGIT_NAMES


@dataclass(frozen=True)
class PreShape:
    """A grasp type: open and closed hand, how it is placed, which fingers close.

    Angles are degrees. A finger entry is ``(mcp_flexion, mcp_abduction, pip_flexion,
    dip_flexion)``; the thumb's is ``(cmc_flexion, cmc_abduction, cmc_twist,
    mcp_flexion, ip_flexion)`` (the axes of :mod:`hpr.hand.poses`).

    Attributes
    ----------
    name : str
    placement : {"palm", "pinch"}
        Palm over a surface point, or thumb and opposing fingers across an antipodal pair.
    open_deg, closed_deg : dict of str to tuple
        Finger angles at ``t = 0`` and ``t = 1``.
    closing : tuple of str
        Fingers that close; the others keep their open angles.
    opposing : tuple of str
        Fingers whose pads oppose the thumb's (pinch placement).
    width_range : tuple of 2 float
        Object thickness accepted at the placement, metres: along the palm normal
        (palm) or between the antipodal points (pinch).
    """

    name: str
    placement: str
    open_deg: dict
    closed_deg: dict
    closing: tuple = DIGIT_NAMES
    opposing: tuple = ()
    width_range: tuple = (0.015, 0.10)


def _fingers(spec, **override) -> dict:
    out = {f: spec for f in ("index", "middle", "ring", "pinky")}
    out.update(override)
    return out


#: Grasp types (Feix et al.'s GRASP taxonomy names). Closed poses go beyond where a
#: finger would meet the object or the other digits, so closing always ends at contact.
PRESHAPES: dict[str, PreShape] = {
    p.name: p
    for p in (
        PreShape(
            "power",
            "palm",
            open_deg={**_fingers((0.0, 0.0, 5.0, 3.0)), "thumb": (-15.0, 55.0, 20.0, 0.0, 0.0)},
            closed_deg={**_fingers((90.0, 0.0, 110.0, 80.0)), "thumb": (50.0, 50.0, 35.0, 60.0, 80.0)},
            width_range=(0.015, 0.09),
        ),
        PreShape(
            "spherical",
            "palm",
            open_deg={
                "index": (0.0, 12.0, 5.0, 3.0), "middle": (0.0, 0.0, 5.0, 3.0),
                "ring": (0.0, -10.0, 5.0, 3.0), "pinky": (0.0, -18.0, 5.0, 3.0),
                "thumb": (-15.0, 55.0, 20.0, 0.0, 0.0),
            },
            closed_deg={
                "index": (90.0, 12.0, 110.0, 80.0), "middle": (90.0, 0.0, 110.0, 80.0),
                "ring": (90.0, -10.0, 110.0, 80.0), "pinky": (90.0, -18.0, 110.0, 80.0),
                "thumb": (50.0, 50.0, 35.0, 60.0, 80.0),
            },
            width_range=(0.03, 0.10),
        ),
        PreShape(
            "tripod",
            "pinch",
            open_deg={
                "index": (10.0, 0.0, 10.0, 5.0), "middle": (10.0, 0.0, 10.0, 5.0),
                "ring": (55.0, 0.0, 65.0, 45.0), "pinky": (60.0, 0.0, 65.0, 45.0),
                "thumb": (-15.0, 30.0, 10.0, 0.0, -10.0),
            },
            closed_deg={
                "index": (70.0, 0.0, 60.0, 55.0), "middle": (66.0, 0.0, 60.0, 75.0),
                "ring": (55.0, 0.0, 65.0, 45.0), "pinky": (60.0, 0.0, 65.0, 45.0),
                "thumb": (40.0, -5.0, 15.0, 55.0, 0.0),
            },
            closing=("thumb", "index", "middle"),
            opposing=("index", "middle"),
            width_range=(0.002, 0.07),
        ),
        PreShape(
            "prismatic",
            "pinch",
            open_deg={**_fingers((5.0, 0.0, 10.0, 5.0)), "thumb": (-15.0, 30.0, 10.0, 0.0, -10.0)},
            closed_deg={**_fingers((80.0, 0.0, 60.0, 40.0)), "thumb": (40.0, -5.0, 15.0, 55.0, 0.0)},
            opposing=("index", "middle", "ring"),
            width_range=(0.002, 0.05),
        ),
    )
}  # fmt: skip


@dataclass
class PreShapeTable:
    """A pre-shape sampled along ``t`` (all fingers at the same ``t``).

    ``poses`` (5, G, 45): each finger's joints' axis-angle (zero elsewhere), so a pose
    with one ``t`` per finger is a sum. ``vertices`` (G, V, 3): rest-frame vertices;
    each vertex follows the ``t`` of its ``driver`` finger (its own, or for palm
    vertices the finger weighing most in their skinning, 5: none), so closing needs
    no layer evaluation. ``speed`` (5,): largest vertex speed of each finger per unit
    ``t``, metres. ``thumb_pad``, ``finger_pad`` (3,): rest-frame points where the
    thumb and the opposing fingers first meet when closing (pinch types only).
    ``open_sdf``: signed distance grid of the open hand, rest frame.
    """

    shape: PreShape
    poses: torch.Tensor
    vertices: torch.Tensor
    driver: torch.Tensor
    speed: np.ndarray
    thumb_pad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    finger_pad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    open_sdf: object = None
