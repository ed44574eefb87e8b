"""The benchmark generator: ContactPose-like sequences with trustworthy ground truth.

Grasps (:mod:`hpr.bench.synthesis` describes the stages):

- :mod:`hpr.bench.grasp`: what a grasp is: :class:`~hpr.bench.grasp.GraspConfig`
  (synthesis parameters) and :class:`~hpr.bench.grasp.Grasp` (one result).
- :mod:`hpr.bench.preshapes`: the grasp types (:data:`~hpr.bench.preshapes.PRESHAPES`);
  every per-digit array follows :data:`hpr.hand.model.DIGIT_NAMES` (thumb first).
- :mod:`hpr.bench.hand_frame`: where a hand's palm is, and the wrist rotation and
  translation that put it somewhere.
- :mod:`hpr.bench.hand_samples`: dense samples of the hand's skin and their distances.
- :mod:`hpr.bench.object_distance`: signed distance to a rigid object (grid, exact near
  the surface).
- :mod:`hpr.bench.synthesis`: the grasp synthesiser (pre-shape, approach, close, rank,
  polish, check) and :func:`~hpr.bench.synthesis.synthesize_grasps`; its stages
  :mod:`hpr.bench.placement` (placing the open hand) and :mod:`hpr.bench.polish`
  (polish in PCA space, exact acceptance check).

Motion and ground truth:

- :mod:`hpr.bench.trajectory`: smooth, human-like 6-DoF object trajectories
  (minimum-jerk segments, rotations on SO(3)) and a check of their speed and
  acceleration limits.
- :mod:`hpr.bench.true_hand`: the real hand behind a stored grasp (fit error, soft
  tissue), which the ground-truth contact is made from.
- :mod:`hpr.bench.contact_gt`: the ground-truth contact map per object vertex, a
  simulated thermal capture stored as ContactPose stores one.

The data set:

- :mod:`hpr.bench.ground_truth`: one grasp as a sequence along a trajectory, and its
  ground-truth contact capture and map.
- :mod:`hpr.bench.make`: ``hpr bench make``, from object meshes to a data set.

Grasps and trajectories are written in the ContactPose layout with
:func:`hpr.data.contactpose.write_contactpose_grasp`, so the same reader loads them.
"""
