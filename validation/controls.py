"""Negative controls: the same sequence changed so that the hand cannot hold the object.

A simulator's "held" means something only if grasps that cannot hold are judged
dropped. ``hpr validate --control NAME`` applies one of these to every sequence before
it is replayed:

- ``no_hand``: the hand taken out of reach, 1 m from the object against gravity for
  the whole sequence (the object then moves under gravity alone);
- ``open``: the fingers opened to the flat pose (every finger joint at zero rotation,
  MANO's flat hand); where the straightened fingers would then pass through the
  object (they do for every wrap grasp), the open hand is backed off along its palm
  normal until no vertex is inside, so it rests against the object instead of
  starting impossibly deep in it;
- ``away``: the hand moved along its palm normal, away from the object, until no hand
  vertex lies within ``clearance`` (5 mm) of the object's surface in any frame. The
  move is fixed in the object's frame, so the hand keeps its pose relative to the
  object, only further out; it never passes into the object, unlike a move towards the
  hand's centroid, which pushes a hand that wraps a handle into it (the control of
  issue 5 held a cup that way).
"""

from __future__ import annotations

import numpy as np

from hpr.errors import HprError

#: Names accepted by :func:`apply_control` and ``hpr validate --control``.
CONTROLS = ("no_hand", "open", "away")

#: How far ``no_hand`` puts the hand, metres.
OUT_OF_REACH = 1.0


def apply_control(sequence, hand, control: str, *, clearance: float = 0.005):
    """The sequence as negative control ``control`` changes it (see the module docstring).

    Parameters
    ----------
    sequence : hpr.data.Sequence
    hand : HandModel
    control : {"no_hand", "open", "away"}
    clearance : float
        ``away``: the smallest distance left between hand and object, metres.

    Returns
    -------
    hpr.data.Sequence
        With ``meta["negative_control"]`` set (and ``meta["hand_moved_m"]`` for ``away``).
    """
    check_control(control)
    if control == "no_hand":
        return remove_hand(sequence)
    if control == "open":
        opened = open_fingers(sequence)
        return move_hand_off(opened, hand, 0.0, control="open")
    return move_hand_off(sequence, hand, clearance)


def check_control(control: str) -> None:
    """HprError unless ``control`` is one of :data:`CONTROLS`."""
    if control not in CONTROLS:
        raise HprError(f"unknown negative control '{control}' (known: {', '.join(CONTROLS)})")


def remove_hand(sequence):
    """The hand :data:`OUT_OF_REACH` metres from the object, against gravity, in every frame."""
    up = -np.asarray(sequence.gravity, dtype=np.float64)
    norm = np.linalg.norm(up)
    up = up / norm if norm > 0 else np.array([0.0, 1.0, 0.0])
    hand_transl = sequence.object_transl + OUT_OF_REACH * up  # the wrist sits near hand_transl
    return sequence.replace(hand_transl=hand_transl, meta={**sequence.meta, "negative_control": "no_hand"})


def open_fingers(sequence):
    """Every finger joint at zero rotation with a flat mean: MANO's flat hand."""
    shape = (sequence.num_frames, 45) if sequence.per_frame_pose else (45,)
    return sequence.replace(
        hand_pose=np.zeros(shape),
        pose_space="axis_angle",
        flat_hand_mean=True,
        meta={**sequence.meta, "negative_control": "open"},
    )


def palm_normal(joint_frames: np.ndarray) -> np.ndarray:
    """(3,) unit normal of the palm plane (wrist, index and little-finger knuckles).

    Parameters
    ----------
    joint_frames : (16, 4, 4) float
        World frames of the joints, MANO's order (0 wrist, 1 index MCP, 7 little MCP).
    """
    wrist, index, little = joint_frames[0, :3, 3], joint_frames[1, :3, 3], joint_frames[7, :3, 3]
    n = np.cross(index - wrist, little - wrist)
    norm = np.linalg.norm(n)
    if not norm > 1e-9:
        raise HprError("the hand's knuckles are collinear with its wrist; no palm normal")
    return n / norm


def move_hand_off(
    sequence, hand, clearance: float = 0.005, *, step: float = 0.001, max_distance: float = 0.5, control: str = "away"
):
    """The hand moved along its palm normal, away from the object, until it is ``clearance`` clear.

    The palm normal is taken at frame 0 and signed to point from the object's centre of
    mass towards the palm's side of the hand, so the move takes the palm away from the
    object. The offset is fixed in the object's frame (it turns with the object). The
    distance is the first multiple of ``step`` at which the object's distance grid
    puts every hand vertex of every frame outside the object by ``clearance`` plus one
    grid cell (its interpolation error), confirmed with exact distances
    (:func:`hpr.metrics.surface_distances`): at most a cell and a step further than
    the least distance that clears.

    ``control`` names the control in the sequence's meta.

    Returns
    -------
    hpr.data.Sequence
        ``meta["hand_moved_m"]`` says how far.

    Raises
    ------
    HprError
        No such distance within ``max_distance``.
    """
    import torch

    from hpr.geometry.rotations import axis_angle_to_matrix_np
    from hpr.geometry.sdf import ObjectSDF
    from hpr.metrics import surface_distances
    from validation.hand_parts import pose_hand

    posed = pose_hand(hand, sequence)
    rot = axis_angle_to_matrix_np(sequence.object_rotvec)  # (T, 3, 3)
    com0 = rot[0] @ sequence.object.center_of_mass + sequence.object_transl[0]
    normal = palm_normal(posed.joint_frames[0])
    palm_centre = posed.joint_frames[0, [0, 1, 7], :3, 3].mean(axis=0)
    away = normal if normal @ (palm_centre - com0) > 0 else -normal
    local_dir = rot[0].T @ away  # fixed in the object's frame

    # Hand vertices in the object's frame, every frame: the move adds d * local_dir.
    local = np.einsum("tji,tvj->tvi", rot, posed.vertices - sequence.object_transl[:, None, :])
    grid = ObjectSDF.from_object(sequence.object)
    cell = float(grid.cell)
    points = torch.from_numpy(local.reshape(-1, 3))
    direction = torch.from_numpy(local_dir)
    steps = int(np.ceil(max_distance / step))
    for k in range(steps + 1):
        d = k * step
        with torch.no_grad():
            screened = grid(points + d * direction)
        # Trilinear interpolation errs by less than a cell; confirm exactly below.
        if float(screened.min()) < clearance + cell:
            continue
        offsets = d * np.einsum("tij,j->ti", rot, local_dir)
        moved = posed.vertices + offsets[:, None, :]
        # With no clearance asked the screen alone proves "outside".
        if (
            clearance <= 0
            or np.isinf(
                surface_distances(
                    moved, sequence.object, sequence.object_rotvec, sequence.object_transl, within=clearance
                )
            ).all()
        ):
            meta = {**sequence.meta, "negative_control": control, "hand_moved_m": float(d)}
            return sequence.replace(hand_transl=sequence.hand_transl + offsets, meta=meta)
    raise HprError(
        f"sequence '{sequence.name}': moving the hand {max_distance * 100:g} cm along its palm normal "
        f"leaves it within {clearance * 1e3:g} mm of the object"
    )
