"""The skeleton of the built-in hand: reference digits and MANO's 16 rest joints.

Step 1 of the generator (:mod:`hpr.hand.generator`): the joints are placed from adult
proportions, with hand length (wrist crease to middle fingertip) 185 mm, between the
adult male and female means of 189 and 172 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hpr.hand.model import DIGIT_JOINTS

#: Hand length of the reference geometry below (wrist joint to middle fingertip), m.
REFERENCE_HAND_LENGTH = 0.185


@dataclass(frozen=True)
class DigitSpec:
    """One digit of the reference right hand (hand length 185 mm), metres and degrees.

    Attributes
    ----------
    base : (3,) float
        First joint of the chain (MCP for fingers, CMC for the thumb).
    yaw_deg : (3,) float
        Direction of each segment in the palm plane: degrees from +x towards +z.
    pitch_deg : (3,) float
        Tilt of each segment out of the palm plane, degrees towards +y (dorsal).
    lengths : (3,) float
        Segment lengths: joint to joint, the last one from the last joint to the skin
        at the fingertip.
    radii : (4,) float
        Skin radius at the three joints and at the fingertip (sideways; the
        dorsal-palmar radius is ``flatten`` times this).
    flatten : float
        Dorsal-palmar over sideways thickness.
    """

    base: tuple[float, float, float]
    yaw_deg: tuple[float, float, float]
    pitch_deg: tuple[float, float, float]
    lengths: tuple[float, float, float]
    radii: tuple[float, float, float, float]
    flatten: float = 0.88


#: The reference digits. Segment lengths are Buchholz et al.'s (1992) fractions of hand
#: length (metacarpal / proximal / middle / distal: thumb 0.25/0.20/-/0.16, index
#: 0.37/0.27/0.14/0.10, middle 0.37/0.28/0.17/0.11, ring 0.34/0.26/0.17/0.11, little
#: 0.30/0.21/0.12/0.09), the finger phalanges scaled together so that wrist to middle fingertip is 185 mm with the MCP
#: joint 87 mm from the wrist; the distal segment includes the pulp. Radii follow adult
#: finger breadths (about 20 mm at the proximal phalanx of the middle finger).
DIGIT_SPECS = {
    "index": DigitSpec((0.0842, 0.0030, -0.0290), (-6.0, -6.0, -6.0), (0.0, 0.0, 0.0),
                       (0.0437, 0.0237, 0.0218), (0.0098, 0.0088, 0.0079, 0.0071)),
    "middle": DigitSpec((0.0870, 0.0030, -0.0085), (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0),
                        (0.0453, 0.0287, 0.0241), (0.0100, 0.0090, 0.0081, 0.0073)),
    "ring": DigitSpec((0.0842, 0.0030, 0.0118), (5.0, 5.0, 5.0), (0.0, 0.0, 0.0),
                      (0.0422, 0.0278, 0.0222), (0.0094, 0.0085, 0.0077, 0.0070)),
    "pinky": DigitSpec((0.0777, 0.0025, 0.0305), (11.0, 11.0, 11.0), (0.0, 0.0, 0.0),
                       (0.0340, 0.0194, 0.0194), (0.0086, 0.0076, 0.0069, 0.0063)),
    "thumb": DigitSpec((0.0220, -0.0060, -0.0200), (-42.0, -32.0, -26.0), (-15.0, -10.0, -8.0),
                       (0.0460, 0.0363, 0.0310), (0.0140, 0.0105, 0.0095, 0.0083), flatten=0.95),
}  # fmt: skip


@dataclass
class Skeleton:
    """Joint positions and per-digit geometry of the rest hand.

    Attributes
    ----------
    joints : (16, 3) float
        MANO's joints, metres.
    tips : dict of str -> (3,) float
        Skin point at each fingertip.
    radii : dict of str -> (4,) float
        Skin radius at each joint of the chain and at the tip.
    flatten : dict of str -> float
        Dorsal-palmar over sideways thickness of each digit.
    scale : float
        Hand length over the reference 185 mm (every length is scaled by it).
    """

    joints: np.ndarray
    tips: dict
    radii: dict
    flatten: dict
    scale: float

    def chain_points(self, digit: str) -> np.ndarray:
        """(4, 3) float: the three joints of a digit and its fingertip."""
        return np.vstack([self.joints[list(DIGIT_JOINTS[digit])], self.tips[digit][None]])


def _direction(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    return np.array([np.cos(pitch) * np.cos(yaw), np.sin(pitch), np.cos(pitch) * np.sin(yaw)])


def build_skeleton(hand_length: float = REFERENCE_HAND_LENGTH) -> Skeleton:
    """Place MANO's 16 joints and the five fingertips for a hand of the given length.

    Parameters
    ----------
    hand_length : float
        Wrist joint to middle fingertip, metres; the reference geometry is scaled.
    """
    s = hand_length / REFERENCE_HAND_LENGTH
    joints = np.zeros((16, 3))
    tips, radii, flatten = {}, {}, {}
    for digit, spec in DIGIT_SPECS.items():
        points = [np.asarray(spec.base, dtype=np.float64)]
        for yaw, pitch, length in zip(spec.yaw_deg, spec.pitch_deg, spec.lengths):
            points.append(points[-1] + length * _direction(yaw, pitch))
        for j, p in zip(DIGIT_JOINTS[digit], points[:3]):
            joints[j] = p * s
        tips[digit] = points[3] * s
        radii[digit] = np.asarray(spec.radii) * s
        flatten[digit] = spec.flatten
    return Skeleton(joints=joints, tips=tips, radii=radii, flatten=flatten, scale=s)
