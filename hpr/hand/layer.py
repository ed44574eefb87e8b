"""The differentiable hand layer: MANO's linear blend skinning in torch.

Batched over frames, float32 or float64, CPU or CUDA. Follows MANO's definition
(Romero et al., "Embodied Hands", SIGGRAPH Asia 2017): shape blend shapes, joint
regression, pose blend shapes over the 15 finger joints, forward kinematics along the
kinematic tree, then skinning. The global rotation turns the hand about its wrist
joint, and the translation is added last (the convention of manopth and smplx).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn

from hpr.geometry.rotations import axis_angle_to_matrix
from hpr.hand.model import OPENPOSE_ORDER, HandModel


@dataclass
class HandOutput:
    """What :class:`HandLayer` computes for a batch of B poses.

    Attributes
    ----------
    vertices : (B, V, 3) tensor
        Posed mesh vertices, metres.
    joints16 : (B, 16, 3) tensor
        Native MANO joints (wrist, index1-3, middle1-3, pinky1-3, ring1-3, thumb1-3).
    joints21 : (B, 21, 3) tensor
        OpenPose order: wrist, then thumb, index, middle, ring, little (4 each, tip last).
    normals : (B, V, 3) tensor
        Unit vertex normals (area-weighted face normals), pointing outwards.
    joint_transforms : (B, 16, 4, 4) tensor
        World transform of each joint's frame (rotation and joint position),
        translation included; a part's rest-pose geometry x maps to
        ``T[:3, :3] @ (x - J_rest) + T[:3, 3]``.
    full_pose : (B, 48) tensor
        Axis-angle of all 16 joints (global first), after the PCA expansion.
    """

    vertices: torch.Tensor
    joints16: torch.Tensor
    joints21: torch.Tensor
    normals: torch.Tensor
    joint_transforms: torch.Tensor
    full_pose: torch.Tensor


class HandLayer(nn.Module):
    """MANO-format hand model as a torch module.

    Parameters
    ----------
    model : HandModel
        The arrays (from :func:`hpr.hand.load_hand_model`).
    ncomps : int
        Number of PCA components used when ``pose_space="pca"`` (MANO's default 6;
        hpr's and the paper's 15).
    flat_hand_mean : bool
        If False (MANO's and ContactPose's convention), ``hands_mean`` is added to the
        finger pose, so zero coefficients give the mean pose.
    pose_space : {"pca", "axis_angle"}
        Finger pose as ``ncomps`` PCA coefficients or as 45 axis-angle values.
    dtype, device : torch dtype and device of the buffers.
    """

    def __init__(
        self,
        model: HandModel,
        *,
        ncomps: int = 15,
        flat_hand_mean: bool = False,
        pose_space: Literal["pca", "axis_angle"] = "pca",
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        if pose_space not in ("pca", "axis_angle"):
            raise ValueError(f"pose_space must be 'pca' or 'axis_angle', not {pose_space!r}")
        if pose_space == "pca" and not 1 <= ncomps <= model.hands_components.shape[0]:
            raise ValueError(f"ncomps must be in 1..{model.hands_components.shape[0]}, not {ncomps}")
        self.model = model
        self.ncomps = int(ncomps)
        self.flat_hand_mean = bool(flat_hand_mean)
        self.pose_space = pose_space
        self.side = model.side
        self.num_betas = int(model.shapedirs.shape[-1])

        def buf(name: str, arr: np.ndarray, kind=dtype) -> None:
            self.register_buffer(name, torch.as_tensor(np.asarray(arr), dtype=kind, device=device))

        buf("v_template", model.v_template)
        buf("shapedirs", model.shapedirs)
        buf("posedirs", model.posedirs.reshape(-1, 135).T.copy())  # (135, V*3)
        buf("J_regressor", model.J_regressor)
        buf("weights", model.weights)
        buf("faces", model.f, torch.long)
        buf(
            "hands_components", model.hands_components[: self.ncomps] if pose_space == "pca" else model.hands_components
        )
        buf("hands_mean", np.zeros(45) if self.flat_hand_mean else model.hands_mean)
        buf("tip_vertex_ids", model.tip_vertex_ids, torch.long)
        buf("openpose_order", OPENPOSE_ORDER, torch.long)
        self.parents = [int(p) for p in model.parents]

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    def finger_pose(self, hand_pose: torch.Tensor) -> torch.Tensor:
        """(B, ncomps) coefficients or (B, 45) axis-angle -> (B, 45) axis-angle."""
        if self.pose_space == "pca":
            if hand_pose.shape[-1] != self.ncomps:
                raise ValueError(f"hand_pose has {hand_pose.shape[-1]} values, expected {self.ncomps} PCA coefficients")
            return hand_pose @ self.hands_components + self.hands_mean
        if hand_pose.shape[-1] != 45:
            raise ValueError(f"hand_pose has {hand_pose.shape[-1]} values, expected 45 axis-angle values")
        return hand_pose + self.hands_mean

    def forward(
        self,
        *,
        hand_pose: torch.Tensor,
        global_orient: torch.Tensor | None = None,
        betas: torch.Tensor | None = None,
        transl: torch.Tensor | None = None,
    ) -> HandOutput:
        """Pose the hand.

        Parameters
        ----------
        hand_pose : (B, ncomps) or (B, 45) tensor
            Finger pose, in the layer's ``pose_space``.
        global_orient : (B, 3) tensor, optional
            Axis-angle rotation of the whole hand about the wrist joint. Default zero.
        betas : (B, 10) or (10,) tensor, optional
            Shape coefficients. Default zero (the template's shape).
        transl : (B, 3) tensor, optional
            Translation added after the rotation. Default zero.
        """
        batch = hand_pose.shape[0]
        dtype, device = self.v_template.dtype, self.v_template.device
        zeros3 = torch.zeros(batch, 3, dtype=dtype, device=device)
        global_orient = zeros3 if global_orient is None else global_orient
        transl = zeros3 if transl is None else transl
        if betas is None:
            betas = torch.zeros(batch, self.num_betas, dtype=dtype, device=device)
        elif betas.dim() == 1:
            betas = betas.unsqueeze(0).expand(batch, -1)

        full_pose = torch.cat([global_orient, self.finger_pose(hand_pose)], dim=-1)  # (B, 48)
        v_shaped = self.v_template + torch.einsum("vck,bk->bvc", self.shapedirs, betas)
        rest_joints = torch.einsum("jv,bvc->bjc", self.J_regressor, v_shaped)  # (B, 16, 3)

        rot = axis_angle_to_matrix(full_pose.view(batch, 16, 3))  # (B, 16, 3, 3)
        eye = torch.eye(3, dtype=dtype, device=device)
        pose_feature = (rot[:, 1:] - eye).reshape(batch, 135)
        v_posed = v_shaped + (pose_feature @ self.posedirs).view(batch, -1, 3)

        # Forward kinematics: world frame of each joint, one level at a time.
        local = torch.zeros(batch, 16, 4, 4, dtype=dtype, device=device)
        local[:, :, :3, :3] = rot
        local[:, :, 3, 3] = 1.0
        rel = rest_joints.clone()
        rel[:, 1:] = rest_joints[:, 1:] - rest_joints[:, self.parents[1:]]
        local[:, :, :3, 3] = rel
        chain = [local[:, 0]]
        for j in range(1, 16):
            chain.append(chain[self.parents[j]] @ local[:, j])
        world = torch.stack(chain, dim=1)  # (B, 16, 4, 4)

        # Skinning transforms map rest-pose points, not joint-local ones.
        posed_joints = world[:, :, :3, 3]
        skin = world.clone()
        skin[:, :, :3, 3] = posed_joints - torch.einsum("bjcd,bjd->bjc", world[:, :, :3, :3], rest_joints)
        blended = torch.einsum("vj,bjcd->bvcd", self.weights, skin)  # (B, V, 4, 4)
        verts = torch.einsum("bvcd,bvd->bvc", blended[..., :3, :3], v_posed) + blended[..., :3, 3]

        verts = verts + transl[:, None]
        joints16 = posed_joints + transl[:, None]
        world = world.clone()
        world[:, :, :3, 3] = joints16
        tips = verts[:, self.tip_vertex_ids]
        joints21 = torch.cat([joints16, tips], dim=1)[:, self.openpose_order]
        return HandOutput(
            vertices=verts,
            joints16=joints16,
            joints21=joints21,
            normals=vertex_normals(verts, self.faces),
            joint_transforms=world,
            full_pose=full_pose,
        )


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals: (B, V, 3), (F, 3) -> (B, V, 3)."""
    tri = vertices[:, faces]  # (B, F, 3, 3)
    face_n = torch.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0], dim=-1)
    normals = torch.zeros_like(vertices)
    for k in range(3):
        normals = normals.index_add(1, faces[:, k], face_n)
    return normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def pose_sequence_hand(model: HandModel, sequence, frames=None, *, dtype: torch.dtype = torch.float64) -> HandOutput:
    """The hand layer on a sequence's own hand poses, without gradients.

    Parameters
    ----------
    model : HandModel
    sequence : hpr.data.Sequence
        Its ``ncomps``, ``flat_hand_mean`` and ``pose_space`` configure the layer.
    frames : (k,) int, optional
        Frames to pose; default all.
    dtype : torch dtype

    Returns
    -------
    HandOutput
        Batch over the k frames.
    """
    idx = np.arange(sequence.num_frames) if frames is None else np.asarray(frames, dtype=np.int64)
    layer = HandLayer(
        model,
        ncomps=sequence.ncomps,
        flat_hand_mean=sequence.flat_hand_mean,
        pose_space=sequence.pose_space,
        dtype=dtype,
    )

    def tensor(a):
        return torch.as_tensor(np.ascontiguousarray(a), dtype=dtype)

    with torch.no_grad():
        return layer(
            hand_pose=tensor(sequence.finger_pose_per_frame()[idx]),
            global_orient=tensor(sequence.hand_global_orient[idx]),
            betas=tensor(sequence.betas),
            transl=tensor(sequence.hand_transl[idx]),
        )
