"""The benchmark generator: ContactPose-like sequences with trustworthy ground truth.

- :mod:`hpr.bench.trajectory`: smooth, human-like 6-DoF object trajectories
  (minimum-jerk segments, rotations on SO(3)) and a check of their speed and
  acceleration limits.
- :mod:`hpr.bench.contact_gt`: the ground-truth contact map per object vertex, a
  thermal-like falloff with hand-object distance.

Grasps and trajectories are written in the ContactPose layout with
:func:`hpr.data.contactpose.write_contactpose_grasp`, so the same reader loads them.
"""
