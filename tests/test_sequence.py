import numpy as np
import pytest

from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.objects.mesh import ObjectMesh


def _box_object() -> ObjectMesh:
    import trimesh

    box = trimesh.creation.box(extents=(0.06, 0.04, 0.1))
    return ObjectMesh(
        name="box",
        vertices=np.asarray(box.vertices),
        faces=np.asarray(box.faces),
        mass=0.2,
        center_of_mass=np.zeros(3),
        inertia=np.eye(3) * 1e-4,
    )


def make_sequence(frames: int = 5, **changes) -> Sequence:
    rng = np.random.default_rng(1)
    kwargs = dict(
        name="toy",
        object=_box_object(),
        object_rotvec=rng.normal(scale=0.1, size=(frames, 3)),
        object_transl=rng.normal(scale=0.1, size=(frames, 3)),
        hand_global_orient=rng.normal(scale=0.1, size=(frames, 3)),
        hand_transl=rng.normal(scale=0.1, size=(frames, 3)),
        hand_pose=rng.normal(size=15),
        gt_contact=rng.uniform(size=8),
        gt_joints=rng.normal(size=(frames, 21, 3)),
        meta={"source": "test"},
    )
    kwargs.update(changes)
    return Sequence(**kwargs)


def test_save_load_round_trip(tmp_path):
    seq = make_sequence()
    path = seq.save(tmp_path / "toy.npz")
    back = Sequence.load(path)
    assert back.name == "toy" and back.num_frames == 5 and back.meta == {"source": "test"}
    for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose", "gt_contact", "gt_joints", "gravity"):
        np.testing.assert_array_equal(getattr(back, key), getattr(seq, key))
    np.testing.assert_array_equal(back.object.vertices, seq.object.vertices)
    assert back.gt_hand_force is None
    assert back.object.mass == pytest.approx(0.2)


def test_slice_and_per_frame_pose():
    seq = make_sequence(frames=6)
    assert not seq.per_frame_pose and seq.finger_pose_per_frame().shape == (6, 15)
    part = seq.slice(1, 4)
    assert part.num_frames == 3 and part.gt_joints.shape == (3, 21, 3)
    np.testing.assert_array_equal(part.object_transl, seq.object_transl[1:4])


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"hand_transl": np.zeros((4, 3))}, "frame-count mismatch"),
        ({"hand_pose": np.zeros(10)}, "hand_pose has shape"),
        ({"betas": np.zeros(5)}, "betas has shape"),
        ({"gt_contact": np.zeros(3)}, "one per object vertex"),
        ({"object_transl": np.full((5, 3), np.nan)}, "non-finite"),
        ({"fps": 0.0}, "fps must be positive"),
        ({"side": "middle"}, "side must be"),
    ],
)
def test_invalid_sequences_name_the_problem(changes, words):
    with pytest.raises(HprError, match=words):
        make_sequence(**changes)


def test_load_rejects_bad_files(tmp_path):
    missing = tmp_path / "missing.npz"
    with pytest.raises(HprError, match="does not exist"):
        Sequence.load(missing)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(HprError, match="garbage.npz"):
        Sequence.load(garbage)
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, header=np.array('{"format": "something-else"}'))
    with pytest.raises(HprError, match="format"):
        Sequence.load(wrong)
