"""Hand models in MANO's format and the differentiable hand layer.

- :class:`~hpr.hand.model.HandModel`: the arrays of a MANO-format model (numpy).
- :func:`~hpr.hand.model.load_hand_model`: ``"builtin"``, a MANO ``.pkl``, a folder
  holding ``MANO_RIGHT.pkl``/``MANO_LEFT.pkl``, or an exported ``.npz``.
- :class:`~hpr.hand.layer.HandLayer`: batched, differentiable forward kinematics.
"""

from hpr.hand.model import HandModel, load_hand_model
from hpr.hand.layer import HandLayer, HandOutput

__all__ = ["HandModel", "HandLayer", "HandOutput", "load_hand_model"]
