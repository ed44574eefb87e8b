"""The parameters of the built-in hand's generator (:class:`BuiltinHandConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from hpr.hand.generator.skeleton import REFERENCE_HAND_LENGTH


@dataclass(frozen=True)
class BuiltinHandConfig:
    """Parameters of the generator (defaults give the shipped model).

    Attributes
    ----------
    hand_length : float
        Wrist joint to middle fingertip at betas = 0, metres (185 mm).
    grid_step : float
        Marching-cubes cell, metres, before remeshing (fine enough to resolve the gaps
        between fingers).
    edge_per_radius : float
        Target edge length as a fraction of the local skin radius.
    min_edge, max_edge : float
        Bounds on the target edge length, metres.
    remesh_iterations : int
        Rounds of split / collapse / flip / smooth (8).
    weight_smoothing_steps : int
        Diffusion steps of the skinning weights over the surface graph (4), each
        moving a vertex's weights halfway to its neighbours' mean.
    max_influences : int
        Joints kept per vertex (4).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "hand_length": "(0, inf)",
        "grid_step": "(0, inf)",
        "edge_per_radius": "(0, inf)",
        "min_edge": "(0, inf)",
        "max_edge": "(0, inf)",
        "max_influences": "[1, inf)",
    }

    hand_length: float = REFERENCE_HAND_LENGTH
    grid_step: float = 0.002
    edge_per_radius: float = 0.52
    min_edge: float = 0.0034
    max_edge: float = 0.0068
    remesh_iterations: int = 8
    weight_smoothing_steps: int = 4
    max_influences: int = 4
