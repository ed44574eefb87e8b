"""hpr: physically plausible hand-object pose refinement with differentiable forces.

The package is organised by concept:

- :mod:`hpr.hand`     hand models in MANO's format and the differentiable layer
- :mod:`hpr.objects`  object meshes, units and mass properties
- :mod:`hpr.geometry` rotations, signed distances
- :mod:`hpr.data`     the sequence type, sequence files, ContactPose, noise
- :mod:`hpr.cli`      the ``hpr`` command

The MuJoCo stage lives in the sibling package :mod:`validation`.
All quantities are SI (metres, kilograms, seconds, newtons).
"""

__version__ = "0.1.0"

from hpr.errors import HprError

__all__ = ["HprError", "__version__"]
