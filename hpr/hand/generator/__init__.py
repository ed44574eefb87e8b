"""The generator of hpr's built-in hand: a MANO-format right hand from anthropometric data.

MANO's files are licensed and cannot ship, so hpr generates its own hand with the same
keys and meanings (see :mod:`hpr.hand.model`). ``python -m hpr.hand.generator --out PATH``
writes the model; the shipped copy is ``hpr/hand/data/builtin_right.npz``, and a test
regenerates it and compares. Generation is deterministic (fixed seed, no threads). This
package runs at build time only: at run time hpr loads the shipped file
(:func:`hpr.hand.loading.load_hand_model`).

Modules, in the order generation uses them:

- :mod:`~hpr.hand.generator.config`: :class:`BuiltinHandConfig`, the generator's parameters;
- :mod:`~hpr.hand.generator.skeleton`: the reference digits and the 16 rest joints;
- :mod:`~hpr.hand.generator.skin`: the skin's distance field and its meshing;
- :mod:`~hpr.hand.generator.remesh`: marching cubes and isotropic remeshing of any field;
- :mod:`~hpr.hand.generator.rigging`: skinning weights, joint regressor, fingertips, shapedirs;
- :mod:`~hpr.hand.generator.build`: :func:`generate_builtin_hand`, all of it together;
- ``__main__``: the command line.


Canonical frame (right hand, rest pose = flat hand, betas = 0), metres:

- the wrist joint is at the origin;
- the fingers point along **+x** (middle fingertip at x ~ 0.185);
- the back of the hand faces **+y**, the palm faces **-y**;
- the thumb is on the **-z** side (index at z < 0, little finger at z > 0), so that
  ``cross(index1 - wrist, pinky1 - wrist)`` points palmar, as for any right hand.

How it is built:

1. **Skeleton.** The 16 joints in MANO's order are placed from adult proportions:
   hand length (wrist crease to middle fingertip) 185 mm, between the adult male and
   female means of 189 and 172 mm; phalanx lengths follow the ratios of Buchholz,
   Armstrong and Goldstein (Ergonomics 35(3), 1992), adjusted so that the distal
   segment includes the pulp beyond the distal phalanx.
2. **Skin.** A signed distance field: a smooth union of tapered capsules per finger
   segment (slightly flattened dorsal-palmar), a rounded palm slab (a planar polygon
   thickened by a radius that grows towards the wrist), a thick thenar capsule for the
   thumb metacarpal, and an elliptical wrist stub with a rounded end. It is meshed by
   marching cubes (scikit-image) on a fine grid and then remeshed isotropically
   (Botsch & Kobbelt 2004: split long edges, collapse short ones under the link
   condition, flip for valence 6, tangential smoothing, projection back onto the
   field's zero level). Every operation keeps a closed, consistently oriented
   2-manifold; the result is checked (watertight, genus 0, no self-intersection).
   Edge length follows the local radius, so fingers get finer triangles than the palm.
3. **Skinning weights.** Each vertex belongs softly to a region (palm, or one of the
   five finger chains) by the primitives' distance values. Along a finger chain the
   weights are products of smooth ramps centred on each joint, with half-widths
   proportional to the local thickness (a ramp narrower than about 1.5x the distance
   from the joint centre to the inner skin folds the skin at 90 degrees). The weights
   are then diffused over the surface graph, cut to the 4 largest, and normalised.
4. **J_regressor.** For each joint, non-negative weights summing to one over the ring
   of vertices around it that reproduce the joint exactly and are as uniform as
   possible. Because the rows are affine combinations, any affine change of the
   surface moves the joints the same way.
5. **shapedirs.** Ten linear deformation fields of the template (overall scale, palm
   length, palm breadth, hand thickness, finger thickness, and the length of each of
   the five digits), weighted by anthropometric standard deviations and orthogonalised
   by PCA (a singular value decomposition), so betas ~ N(0, 1) sample adult hands.
6. **posedirs are zero**: the built-in hand has no pose-corrective blend shapes; it is
   pure linear blend skinning.
7. **Joint frames and limits** (``joint_axes``, ``joint_limits``) and the **pose PCA**
   (``hands_components``, ``hands_mean``) come from :mod:`hpr.hand.poses`.
"""

from hpr.hand.generator.build import generate_builtin_hand
from hpr.hand.generator.config import BuiltinHandConfig

__all__ = ["BuiltinHandConfig", "generate_builtin_hand"]
