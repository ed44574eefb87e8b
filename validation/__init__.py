"""hpr's MuJoCo stage: replay a (refined) sequence in simulation and score it.

- :mod:`validation.coacd_cache`  convex decomposition of object meshes, cached on disk
- :mod:`validation.scene`        :func:`build_scene`: object hulls, hand parts, welds, mocap
- :mod:`validation.replay`       :func:`replay` along the trajectory, :func:`static_hold_test`
- :mod:`validation.result`       :class:`ValidationResult`, one per sequence
- :mod:`validation.validate`     :func:`validate_sequence`, :func:`validate_many` (``hpr validate``)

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
    "convex_decomposition": "validation.coacd_cache",
}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'validation' has no attribute {name!r}")
