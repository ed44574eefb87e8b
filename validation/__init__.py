"""hpr's MuJoCo stage: replay a (refined) sequence in simulation and score it.

- :mod:`validation.decomposition` convex decomposition of object meshes (CoACD), cached on disk
- :mod:`validation.fidelity`     how far the hulls bulge outside and cut into the mesh
- :mod:`validation.scene`        :func:`build_scene`: object hulls, hand parts, welds, mocap
- :mod:`validation.replay`       :func:`replay` along the trajectory, :func:`static_hold_test`
- :mod:`validation.contacts`     hand-object contacts of a simulated state and their world forces
- :mod:`validation.result`       :class:`ValidationResult`, one per sequence
- :mod:`validation.validate`     :func:`validate_sequence`, :func:`validate_many` (``hpr validate``)
- :mod:`validation.hand_parts`   the posed hand's rigid parts for the scene
- :mod:`validation.contact_mixing` MuJoCo's mixing of two geoms' contact parameters
- :mod:`validation.pair_filter`  exact collision culling of hand-object hull pairs for replays
- :mod:`validation.sim_warnings` MuJoCo's warning counters by name (from ``mujoco.mjtWarning``)
- :mod:`validation.controls`     negative controls: no hand, open hand, hand moved away
- :mod:`validation.pybullet_protocol` ObMan/GraspTTA's simulation displacement in PyBullet
- :mod:`validation.summary`      verdict counts and the two protocols' agreement, for the terminal

What a refinement hands the validator is :class:`hpr.learned.LearnedPhysics`; no
module here imports the refiner.

Heavy imports (mujoco, coacd, torch) happen inside these modules, not here, so
``import validation`` stays cheap.
"""

from __future__ import annotations

__all__ = [
    "SceneConfig",
    "ReplayConfig",
    "ValidateConfig",
    "ValidationResult",
    "build_scene",
    "replay",
    "static_hold_test",
    "validate_sequence",
    "validate_many",
    "convex_decomposition",
]

_WHERE = {
    "SceneConfig": "validation.scene",
    "build_scene": "validation.scene",
    "ReplayConfig": "validation.replay",
    "replay": "validation.replay",
    "static_hold_test": "validation.replay",
    "ValidationResult": "validation.result",
    "ValidateConfig": "validation.validate",
    "validate_sequence": "validation.validate",
    "validate_many": "validation.validate",
    "convex_decomposition": "validation.decomposition",
}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'validation' has no attribute {name!r}")
