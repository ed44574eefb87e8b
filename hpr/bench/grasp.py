"""What a grasp is: the parameters of grasp synthesis and the grasp it returns.

:class:`GraspConfig` holds the synthesiser's parameters (what each stage does is in
:mod:`hpr.bench.synthesis`); :class:`Grasp` is one synthesised grasp in the object's
frame, as the hand layer's parameters, with the checks it passed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from hpr.geometry.rotations import axis_angle_to_matrix


@dataclass
class GraspConfig:
    """Parameters of grasp synthesis (SI units; see :mod:`hpr.bench.synthesis`).

    Attributes
    ----------
    strategies : tuple of str
        Pre-shapes (:data:`~hpr.bench.preshapes.PRESHAPES`) drawn from, in turn.
    candidates : int
        Placements drawn per strategy and round (cheap: closing needs no gradients).
    refine_candidates : int
        Best closed candidates polished per round.
    refine_iterations : int
        Adam steps of the polish.
    lr_rotation, lr_translation, lr_pose : float
        Adam step sizes: wrist rotation (rad), wrist translation (m), PCA coefficients.
    target_depth : float
        Squeeze each contact aims for, metres (MuJoCo needs 0.5 to 2 mm to hold).
    depth_tolerance : float
        A squeeze may end this much deeper than ``target_depth``, metres.
    touch_tolerance : float
        Closing phase 1 stops within this of the surface (either side), metres.
    contact_tolerance : float
        A finger touches when its deepest point is at most this far outside, metres.
    keep_depth : float
        The polish keeps every contact finger at least this deep, metres.
    max_penetration : float
        Deepest accepted penetration, both ways, metres (the issue's 2 mm).
    penetration_margin : float
        The polish penalises anything deeper than ``max_penetration`` minus this.
    min_other_fingers : int
        Fingers besides the thumb that must touch.
    start_gap : float
        Palm placements start this far from the surface before approaching, metres.
    retreat_limit : float
        Furthest a palm placement backs away from the object to clear it, metres.
    pinch_retreat_limit : float
        The same for pinch placements (further, and the pads no longer reach the pair).
    roll_samples : int
        Rolls about the pinch axis (or finger directions for palm placements) tried.
    clearance_points : int
        Object vertices (at most) tested against the open hand when placing it.
    close_step : float
        Largest closing step, in units of ``t``.
    min_close_step : float
        A finger whose step falls below this stops where it is.
    close_iterations : int
        Most closing steps.
    com_weight : float
        Ranking cost per metre between the contacts' centroid and the centre of mass.
    w_contact, w_penetration, w_pose, w_limits : float
        Polish energy weights.
    wrap_reach : float
        The polish also brings into contact every hand segment (the palm and each
        phalanx) that the closed hand holds within this of the surface, metres, as a
        real hand wraps an object with several phalanges and the palm (0 disables).
        A segment's distance here is the polish's soft minimum, which saturates
        near 20 mm (its filler for points of other segments), so reaches of 18 mm
        and more all act alike: every segment nearer than about 18 mm is pulled, and
        farther ones get no gradient.
    w_wrap : float
        Weight of that wrap term, per segment (as ``w_contact`` per finger).
    min_wrist_distance : float
        Two grasps are distinct when their wrists are at least this far apart, metres ...
    min_wrist_angle_deg : float
        ... or their wrist orientations differ by at least this, degrees.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "candidates": "[1, inf)",
        "refine_candidates": "[1, inf)",
        "roll_samples": "[1, inf)",
        "clearance_points": "[1, inf)",
        "close_step": "(0, inf)",
        "min_close_step": "(0, inf)",
    }

    strategies: tuple[str, ...] = ("power", "spherical", "tripod", "prismatic")
    candidates: int = 32
    refine_candidates: int = 8
    refine_iterations: int = 60
    lr_rotation: float = 0.004
    lr_translation: float = 0.0004
    lr_pose: float = 0.01
    target_depth: float = 0.001
    depth_tolerance: float = 0.0004
    touch_tolerance: float = 0.0002
    contact_tolerance: float = 0.0005
    keep_depth: float = 0.0004
    max_penetration: float = 0.002
    penetration_margin: float = 0.0004
    min_other_fingers: int = 2
    start_gap: float = 0.03
    retreat_limit: float = 0.05
    pinch_retreat_limit: float = 0.02
    roll_samples: int = 8
    clearance_points: int = 3000
    close_step: float = 0.04
    min_close_step: float = 0.002
    close_iterations: int = 50
    com_weight: float = 4.0
    w_contact: float = 1e6
    w_penetration: float = 1e7
    w_pose: float = 1.0
    w_limits: float = 10.0
    wrap_reach: float = 0.02
    w_wrap: float = 1e6
    min_wrist_distance: float = 0.02
    min_wrist_angle_deg: float = 30.0


@dataclass
class Grasp:
    """One grasp in the object's frame, as the hand layer's parameters.

    Attributes
    ----------
    global_orient : (3,) float
        Wrist axis-angle (about the wrist joint), object frame.
    transl : (3,) float
        Layer translation, object frame, metres.
    hand_pose : (15,) float
        Finger PCA coefficients (``flat_hand_mean=False``).
    strategy : str
        The pre-shape it came from.
    fingers_in_contact : tuple of str
    finger_distance : (5,) float
        Signed distance of each finger's deepest point to the surface (thumb first),
        metres, negative inside.
    hand_penetration : float
        Deepest hand vertex inside the object, metres (exact distance).
    object_penetration : float
        Deepest object vertex inside the hand, metres (exact distance).
    closure : float
        Distance of the origin from the convex hull of the unit contact normals
        (0: frictionless forces can balance).
    com_distance : float
        Distance from the contacts' centroid to the centre of mass, metres.
    score : float
        Ranking cost (lower is better): ``closure + com_weight * com_distance``.
    accepted : bool
        Passed the contact and penetration checks.
    """

    global_orient: np.ndarray
    transl: np.ndarray
    hand_pose: np.ndarray
    strategy: str
    fingers_in_contact: tuple[str, ...]
    finger_distance: np.ndarray
    hand_penetration: float
    object_penetration: float
    closure: float
    com_distance: float
    score: float
    accepted: bool = False

    @property
    def max_penetration(self) -> float:
        """Deepest penetration either way, metres."""
        return max(self.hand_penetration, self.object_penetration)

    def wrist_matrix(self) -> np.ndarray:
        """(3, 3) wrist rotation (object frame)."""
        return axis_angle_to_matrix(torch.as_tensor(np.asarray(self.global_orient, dtype=np.float64))).numpy()

    def is_distinct_from(self, other: Grasp, config: GraspConfig) -> bool:
        """Far enough from ``other`` in wrist position or orientation."""
        if np.linalg.norm(self.transl - other.transl) >= config.min_wrist_distance:
            return True
        rel = self.wrist_matrix().T @ other.wrist_matrix()
        angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
        return bool(angle >= config.min_wrist_angle_deg)
