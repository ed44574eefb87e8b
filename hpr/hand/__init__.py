"""Hand models in MANO's format and the differentiable hand layer.

- :mod:`~hpr.hand.model`: :class:`HandModel`, the arrays of a MANO-format model (numpy),
  MANO's joint order and constants;
- :mod:`~hpr.hand.loading`: :func:`load_hand_model`, the one loader (``"builtin"``, a
  MANO ``.pkl``, a folder holding ``MANO_RIGHT.pkl``/``MANO_LEFT.pkl``, or an exported
  ``.npz``), cached per process, and :func:`~hpr.hand.loading.builtin_model_path`;
- :mod:`~hpr.hand.mano_pickle`: reading MANO's pickles without chumpy;
- :mod:`~hpr.hand.mirror`: a left hand from a right one, and mirrored poses;
- :mod:`~hpr.hand.layer`: :class:`HandLayer`, batched differentiable forward kinematics;
- :mod:`~hpr.hand.poses`: joint frames and limits, named poses, the pose corpus and PCA;
- :mod:`~hpr.hand.quality`: mesh checks (closed surface, self-intersection, posed quality);
- :mod:`~hpr.hand.export`: a named pose's mesh, written to a file (``hpr hand export``);
- :mod:`~hpr.hand.generator`: the build-time generator of the built-in hand, whose output
  ships as ``hpr/hand/data/builtin_right.npz``.
"""

from hpr.hand.layer import HandLayer, HandOutput
from hpr.hand.loading import load_hand_model
from hpr.hand.model import HandModel

__all__ = ["HandModel", "HandLayer", "HandOutput", "load_hand_model"]
