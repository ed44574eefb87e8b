"""Generating the built-in hand: every step of :mod:`hpr.hand.generator` put together."""

from __future__ import annotations

import numpy as np

from hpr.hand.generator.config import BuiltinHandConfig
from hpr.hand.generator.rigging import joint_regressor, shape_directions, skinning_weights, tip_vertex_ids
from hpr.hand.generator.skeleton import build_skeleton
from hpr.hand.generator.skin import HandField, mesh_hand_surface
from hpr.hand.model import DIGIT_NAMES, MANO_PARENTS, HandModel
from hpr.hand.poses import angles_to_axis_angle, build_pose_corpus, estimate_joint_axes, joint_limits, pose_pca
from hpr.hand.quality import self_intersections, surface_report


def generate_builtin_hand(seed: int = 0, config: BuiltinHandConfig | None = None) -> HandModel:
    """Generate hpr's built-in right hand (deterministic).

    Parameters
    ----------
    seed : int
        Seed of the pose corpus behind the PCA (the geometry uses no randomness).
    config : BuiltinHandConfig, optional
        Generator parameters; the defaults give the shipped model.

    Returns
    -------
    HandModel
        MANO-format right hand with ``joint_axes`` and ``joint_limits``; ``posedirs``
        are zero.
    """
    cfg = config or BuiltinHandConfig()
    sk = build_skeleton(cfg.hand_length)
    fld = HandField(sk)
    verts, faces = mesh_hand_surface(fld, cfg)
    # Generator bugs, not user errors: the parameters are the code's own.
    report = surface_report(verts, faces)
    if not report.closed_sphere or report.volume <= 0:
        raise RuntimeError(f"built-in hand surface is not a closed outward sphere: {report}")
    if len(self_intersections(verts, faces)):
        raise RuntimeError("built-in hand surface intersects itself")
    weights = skinning_weights(verts, faces, fld, cfg)
    regressor = joint_regressor(verts, sk.joints)
    tips = tip_vertex_ids(verts, fld)
    axes = estimate_joint_axes(sk.joints, "right", np.stack([sk.tips[d] for d in DIGIT_NAMES]))
    corpus = angles_to_axis_angle(build_pose_corpus(seed=seed), axes)
    pca = pose_pca(corpus)
    return HandModel(
        v_template=verts,
        shapedirs=shape_directions(verts, fld),
        posedirs=np.zeros((len(verts), 3, 135)),
        J_regressor=regressor,
        weights=weights,
        kintree_table=np.stack([MANO_PARENTS, np.arange(16)]).astype(np.int64),
        f=faces.astype(np.int64),
        hands_components=pca.components,
        hands_mean=pca.mean,
        side="right",
        tip_vertex_ids=tips,
        joint_axes=axes,
        joint_limits=joint_limits(),
        source="builtin",
    )
