"""Pose a hand model by name and write its mesh (what ``hpr hand export`` does)."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hpr.errors import HprError, require_finite

#: Mesh formats trimesh writes that hpr offers, by file suffix.
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off")


@dataclass
class NamedPoseMesh:
    """A hand mesh in a named pose.

    Attributes
    ----------
    vertices : (V, 3) float
        Metres, in the model's canonical frame (wrist joint near the origin).
    faces : (F, 3) int
        Counter-clockwise seen from outside.
    joints : (16, 3) float
        MANO's native joints of the same pose.
    side : str
    pose : str
        Name of the pose.
    """

    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    side: str
    pose: str


def named_pose_mesh(
    model: str | Path = "builtin",
    pose: str = "flat",
    betas: list[float] | np.ndarray | None = None,
    side: str = "right",
) -> NamedPoseMesh:
    """Pose a hand model with a named finger pose (zero global rotation and translation).

    Parameters
    ----------
    model : str or Path
        ``"builtin"``, a MANO ``.pkl``, a folder with MANO's files, or an hpr ``.npz``
        (see :func:`hpr.hand.loading.load_hand_model`).
    pose : str
        A name from :data:`hpr.hand.poses.POSE_NAMES` ("flat", "fist", "mean", ...).
    betas : sequence of float, optional
        Shape coefficients, exactly as many as the model has (10); default zeros.
    side : {"right", "left"}

    Raises
    ------
    HprError
        For a missing or invalid model file, an unknown pose, or bad betas.
    """
    import torch

    from hpr.hand.layer import HandLayer
    from hpr.hand.loading import load_hand_model
    from hpr.hand.poses import named_pose

    try:
        hand = load_hand_model(model, side=side)
    except zipfile.BadZipFile as exc:
        # A truncated .npz fails inside zipfile, which the loader does not translate.
        raise HprError(f"hand model file {model} is not a readable .npz ({exc})") from None
    n_betas = int(hand.shapedirs.shape[-1])
    if betas is None:
        beta_arr = np.zeros(n_betas)
    else:
        beta_arr = np.asarray(betas, dtype=np.float64).ravel()
        require_finite("betas", beta_arr)
        if beta_arr.size != n_betas:
            raise HprError(f"betas: got {beta_arr.size} value(s), the hand model {hand.source or model} has {n_betas}")
        if np.abs(beta_arr).max(initial=0.0) > MAX_ABS_BETA:
            raise HprError(
                f"betas: {np.abs(beta_arr).max():g} is outside +-{MAX_ABS_BETA:g}; shape coefficients are in standard "
                "deviations of the model's shape space, and real hands lie within about +-3"
            )
    finger_pose = named_pose(pose, hand)
    layer = HandLayer(hand, pose_space="axis_angle", flat_hand_mean=True, dtype=torch.float64)
    with torch.no_grad():
        out = layer(
            hand_pose=torch.as_tensor(finger_pose, dtype=torch.float64)[None],
            betas=torch.as_tensor(beta_arr, dtype=torch.float64)[None],
        )
    return NamedPoseMesh(
        vertices=out.vertices[0].numpy(),
        faces=np.asarray(hand.f, dtype=np.int64),
        joints=out.joints16[0].numpy(),
        side=hand.side,
        pose=pose,
    )


#: The largest shape coefficient :func:`export_posed_hand` accepts. MANO's betas are
#: in standard deviations of its shape space (Romero et al. 2017); beyond about 5 the
#: mesh stops looking like a hand, and 1e6 gives one kilometres long.
MAX_ABS_BETA = 10.0


def export_posed_hand(
    out: str | Path,
    model: str | Path = "builtin",
    pose: str = "flat",
    betas: list[float] | np.ndarray | None = None,
    side: str = "right",
) -> NamedPoseMesh:
    """Pose a hand (:func:`named_pose_mesh`) and write its mesh atomically.

    Parameters
    ----------
    out : str or Path
        Output mesh; the suffix picks the format (``.ply``, ``.obj``, ``.stl``, ``.off``).
    model, pose, betas, side
        As for :func:`named_pose_mesh`.

    Returns
    -------
    NamedPoseMesh
        What was written.
    """
    import trimesh

    from hpr.io import atomic_path

    out = Path(out)
    if out.suffix.lower() not in MESH_SUFFIXES:
        raise HprError(
            f"output {out}: unsupported mesh format {out.suffix or '(none)'!r}; use {', '.join(MESH_SUFFIXES)}"
        )
    hand = named_pose_mesh(model=model, pose=pose, betas=betas, side=side)
    mesh = trimesh.Trimesh(hand.vertices, hand.faces, process=False)
    with atomic_path(out) as tmp:
        mesh.export(tmp)
    return hand
