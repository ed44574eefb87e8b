"""The benchmark generator: ContactPose-like sequences with trustworthy ground truth.

- :mod:`hpr.bench.trajectory`: smooth, human-like 6-DoF object trajectories
  (minimum-jerk segments, rotations on SO(3)) and a check of their speed and
  acceleration limits.
- :mod:`hpr.bench.grasp`: grasp synthesis (pre-shape, approach, close, polish).
- :mod:`hpr.bench.true_hand`: the real hand behind a stored grasp (fit error, soft
  tissue), which the ground-truth contact is made from.
- :mod:`hpr.bench.contact_gt`: the ground-truth contact map per object vertex, a
  simulated thermal capture stored as ContactPose stores one.
- :mod:`hpr.bench.make`: ``hpr bench make``, from object meshes to a data set.

Grasps and trajectories are written in the ContactPose layout with
:func:`hpr.data.contactpose.write_contactpose_grasp`, so the same reader loads them.
"""
