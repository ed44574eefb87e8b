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
    for key in (
        "object_rotvec",
        "object_transl",
        "hand_global_orient",
        "hand_transl",
        "hand_pose",
        "gt_contact",
        "gt_joints",
        "gravity",
    ):
        np.testing.assert_array_equal(getattr(back, key), getattr(seq, key))
    np.testing.assert_array_equal(back.object.vertices, seq.object.vertices)
    assert back.gt_hand_force is None
    assert back.object.mass == pytest.approx(0.2)


def test_true_object_pose_is_saved_loaded_and_sliced(tmp_path):
    rng = np.random.default_rng(3)
    truth = {"gt_object_rotvec": rng.normal(size=(6, 3)), "gt_object_transl": rng.normal(size=(6, 3))}
    seq = make_sequence(frames=6, **truth)
    back = Sequence.load(seq.save(tmp_path / "toy.npz"))
    part = seq.slice(2, 5)
    for key, value in truth.items():
        np.testing.assert_array_equal(getattr(back, key), value)
        np.testing.assert_array_equal(getattr(part, key), value[2:5])
    assert make_sequence().gt_object_rotvec is None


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
        ({"gt_object_rotvec": np.zeros((5, 3))}, "come together"),
        ({"gt_object_rotvec": np.zeros((4, 3)), "gt_object_transl": np.zeros((4, 3))}, r"expected \(5, 3\)"),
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


def _rewrite(path, header=None, arrays=None, drop=()):
    """Rewrite a sequence file with some header fields and arrays replaced (as a user's
    own code might write it)."""
    import json

    with np.load(path) as data:
        head = json.loads(str(data["header"]))
        content = {k: data[k] for k in data.files if k != "header"}
    head.update(header or {})
    content.update(arrays or {})
    for key in drop:
        content.pop(key, None)
    np.savez(path, header=np.array(json.dumps(head)), **content)
    return path


@pytest.mark.parametrize(
    "header, arrays, words",
    [
        ({"object_mass": "0.2"}, None, r"header field 'object_mass' must be a number \(kg\) or null, not str"),
        ({"fps": "30"}, None, r"header field 'fps' must be a number, not str"),
        ({"ncomps": True}, None, r"header field 'ncomps' must be an integer, not bool"),
        ({"meta": [1]}, None, r"header field 'meta' must be an object"),
        ({"fps": 1e9}, None, r"fps 1e\+09 is outside the plausible range"),
        (None, {"gravity": np.array([0.0, -9.8])}, r"gravity has shape \(2,\), expected \(3,\)"),
        (None, {"gravity": np.array([0.0, -980.0, 0.0])}, r"gravity has magnitude 980 m/s\^2"),
        (None, {"hand_pose": np.array(["a"] * 15)}, r"field 'hand_pose' must hold numbers, not <U1"),
        (None, {"betas": np.zeros(10, complex)}, r"field 'betas' must hold numbers"),
        (None, {"gt_contact": np.full(8, 2.0)}, r"gt_contact must lie in \[0, 1\]"),
        (None, {"extra": np.zeros(3)}, r"unknown array\(s\) extra"),
        (None, {"object_transl": np.zeros(())}, r"object_transl has shape \(\), expected \(T, 3\)"),
    ],
)
def test_load_validates_every_field(tmp_path, header, arrays, words):
    path = _rewrite(make_sequence().save(tmp_path / "toy.npz"), header, arrays)
    with pytest.raises(HprError, match=words) as info:
        Sequence.load(path)
    message = str(info.value)
    assert message.startswith(f"sequence file {path}") and "\n" not in message


def test_millimetre_object_in_a_sequence_file_is_refused(tmp_path):
    seq = make_sequence()
    path = _rewrite(seq.save(tmp_path / "toy.npz"), arrays={"object_vertices": seq.object.vertices * 1000.0})
    with pytest.raises(HprError, match=r"toy\.npz: object mesh: extent 100 m .*too large.*millimetres"):
        Sequence.load(path)


def _patch_zip(path, edit):
    raw = bytearray(path.read_bytes())
    edit(raw)
    path.write_bytes(bytes(raw))


def test_damaged_zip_structures_are_one_line_errors(tmp_path):
    # zipfile raises NotImplementedError for an unknown compression method and zlib.error
    # for a corrupt deflate stream; neither may escape as a traceback.
    path = make_sequence().save(tmp_path / "toy.npz")
    good = path.read_bytes()

    def unknown_method(raw):
        at = raw.find(b"PK\x01\x02")  # first central-directory entry
        raw[at + 10 : at + 12] = (99).to_bytes(2, "little")

    _patch_zip(path, unknown_method)
    with pytest.raises(HprError, match=r"toy\.npz is not a readable hpr \.npz file"):
        Sequence.load(path)

    def corrupt_stream(raw):
        at = raw.find(b"PK\x03\x04")  # first local header: 30 bytes, then the name, then data
        start = (
            at
            + 30
            + int.from_bytes(raw[at + 26 : at + 28], "little")
            + int.from_bytes(raw[at + 28 : at + 30], "little")
        )
        raw[start : start + 4] = b"\xff\xff\xff\xff"

    path.write_bytes(good)
    _patch_zip(path, corrupt_stream)
    with pytest.raises(HprError, match=r"toy\.npz is not a readable hpr \.npz file"):
        Sequence.load(path)
