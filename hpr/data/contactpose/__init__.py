"""ContactPose on disk: read its grasp folders into a :class:`Sequence`, and write them.

Modules: :mod:`.layout` (file names, folders, poses as stored, the data-set metadata),
:mod:`.ply` (contact-map and object-model PLY files, ContactPose's contact processing),
:mod:`.reader` (:func:`read_contactpose_grasp`), :mod:`.writer`
(:func:`write_contactpose_grasp`). The hand's pose as 4x4 transforms is in
:mod:`hpr.data.hand_frames`, shared with the other data sets' readers.

Layout (Brahmbhatt et al., ECCV 2020; ``facebookresearch/ContactPose``,
``utilities/dataset.py`` and ``docs/doc.md``), under a data-set root ``data/``::

    data/contactpose_data/full{participant}_{intent}/{object}/
        annotations.json        frames[t].oTw, frames[t].hTo (left, right),
                                hands[0 left, 1 right].{valid, moving, joints (21, 3)},
                                cameras{name: valid, K, wTc}
        mano_fits_{10|15}.json  [left, right], each {valid, pose (3 + ncomps), betas (10), mTc}
        {object}.ply            contact map: grey vertex colours in [0, 1], 0 = unobserved
    data/object_models/{object}.ply   object mesh in MILLIMETRES

Poses are ``{translation, rotation}`` with w-first quaternions; everything but the
object models is in metres. Transform names read "pose of B in A" = ``aTb``:
``wTo = inv(oTw)`` is the object-to-world pose; ``oTh`` is the hand in the object frame
(identity for a hand that is not "moving", ``inv(hTo)`` per frame for one that is);
``hTm = inv(mTc)``. The MANO mesh in the object frame is ``oTh @ hTm @ MANO(pose,
betas)``, MANO posed with its global axis-angle ``pose[:3]`` (about the wrist joint)
and no translation, ``flat_hand_mean = False``. A non-moving hand's ``joints`` are in
the object frame, a moving hand's in its own frame ``h``.

World frame and gravity: ContactPose's world is the OptiTrack frame. Motive (OptiTrack's
software, 1.7 and later) uses a right-handed Y-up frame whose ground plane is set at
calibration (v21.wiki.optitrack.com, "Coordinate System"), so gravity is taken as
(0, -9.8, 0) m/s^2, the paper's direction too. ContactPose does not record its up axis;
pass ``gravity=`` if a recording used another convention.


Files hpr adds (ContactPose has no forces, masses or frame rate):

- ``hpr_dataset.json`` at the data-set root (beside ``contactpose_data/``): ``format``,
  ``hand_model`` (``"builtin"`` or ``"mano"``), ``ncomps``, ``fps``, ``gravity``,
  ``contact_encoding`` (``"raw"``: the PLY colours are the contact values, as in hpr's
  benchmark v1; ``"contactpose"``: a capture as ContactPose stores one, 0 unobserved,
  read through :func:`contactpose_texture_proc`, as in benchmark v2),
  ``object_masses`` {object: kg}, ``generator`` {name, version, seed, ...}.
- ``hpr_gt_force.json`` per grasp: ``format``, ``frame`` ("world"), ``units`` ("N"),
  ``force`` (T, 3), the hand's net force on the object per frame.
"""

from hpr.data.contactpose.layout import (
    ANNOTATIONS_FILE,
    CAMERA_NAMES,
    CONTACTPOSE_FPS,
    CONTACTPOSE_GRAVITY,
    DATASET_FORMAT,
    DATASET_META_FILE,
    GRASPS_SUBDIR,
    GT_FORCE_FILE,
    GT_FORCE_FORMAT,
    HAND_INDEX,
    MODELS_SUBDIR,
    QUATERNION_NORM_TOLERANCE,
    SESSION_PATTERN,
    find_dataset_metadata,
    find_mano_fits,
    find_object_model,
    grasp_name,
    matrix_to_pose,
    metadata_problems,
    parse_grasp_dir,
    pose_to_matrix,
    read_flag,
    read_json,
    update_dataset_metadata,
)
from hpr.data.contactpose.ply import contactpose_texture_proc, read_contact_ply, write_ply
from hpr.data.contactpose.reader import ContactPoseHand, read_contactpose_grasp, read_gt_force, resolve_hand_model
from hpr.data.contactpose.writer import write_contactpose_grasp

__all__ = [
    "ANNOTATIONS_FILE",
    "CAMERA_NAMES",
    "CONTACTPOSE_FPS",
    "CONTACTPOSE_GRAVITY",
    "DATASET_FORMAT",
    "DATASET_META_FILE",
    "GRASPS_SUBDIR",
    "GT_FORCE_FILE",
    "GT_FORCE_FORMAT",
    "HAND_INDEX",
    "MODELS_SUBDIR",
    "QUATERNION_NORM_TOLERANCE",
    "SESSION_PATTERN",
    "ContactPoseHand",
    "contactpose_texture_proc",
    "find_dataset_metadata",
    "find_mano_fits",
    "find_object_model",
    "grasp_name",
    "matrix_to_pose",
    "metadata_problems",
    "parse_grasp_dir",
    "pose_to_matrix",
    "read_contact_ply",
    "read_contactpose_grasp",
    "read_flag",
    "read_gt_force",
    "read_json",
    "resolve_hand_model",
    "update_dataset_metadata",
    "write_contactpose_grasp",
    "write_ply",
]
