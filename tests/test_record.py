"""rerun recordings: entity tree and row counts read back with rerun's own reader."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import make_tiny_hand_model

from hpr.errors import HprError


@pytest.fixture(autouse=True)
def _home(tmp_path, monkeypatch):
    # rerun writes analytics settings under HOME.
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


def _box(size=0.04, mass=0.1):
    import trimesh

    from hpr.objects.mesh import ObjectMesh

    mesh = trimesh.creation.box(extents=(size, size, size))
    return ObjectMesh(
        name="box", vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), mass=mass,
        center_of_mass=np.zeros(3), inertia=np.eye(3) * mass * size**2 / 6, source="test",
    )  # fmt: skip


def _sequence(num_frames=7, name="g"):
    from hpr.data.sequence import Sequence

    t = np.linspace(0, 1, num_frames)[:, None]
    rng = np.random.default_rng(1)
    return Sequence(
        name=name,
        object=_box(),
        object_rotvec=np.hstack([np.zeros((num_frames, 1)), 0.3 * t, np.zeros((num_frames, 1))]),
        object_transl=np.hstack([np.zeros((num_frames, 1)), 0.1 * t, np.zeros((num_frames, 1))]),
        hand_global_orient=np.zeros((num_frames, 3)),
        hand_transl=np.hstack([np.zeros((num_frames, 1)), 0.1 * t, np.zeros((num_frames, 1))]) + [0.0, 0.0, 0.05],
        hand_pose=rng.normal(scale=0.3, size=15),
        gt_hand_force=np.tile([0.0, 0.98, 0.0], (num_frames, 1)),
        gt_joints=rng.normal(scale=0.05, size=(num_frames, 21, 3)),
    )


def _refinement(seq, hand, epochs=5, active=(3, 5, 6)):
    """A RefinementResult by hand: known forces on known vertices."""
    from hpr.record import hand_vertices_and_joints
    from hpr.refine.result import RefinementResult

    T, N = seq.num_frames, seq.object.num_vertices
    refined = seq.replace(object_transl=seq.object_transl + [0.0, 0.002, 0.0])
    verts, joints = hand_vertices_and_joints(refined, hand)
    normal = np.zeros((T, N, 3), np.float32)
    friction = np.zeros((T, N, 3), np.float32)
    normal[:, list(active)] = [0.0, 2.0, 0.0]
    friction[:, active[0]] = [0.5, 0.0, 0.0]
    normal[:, 0] = [0.0, 1e-5, 0.0]  # below min_force: not drawn
    prob = np.zeros((T, N), np.float32)
    prob[:, list(active)] = 0.9
    energy = {
        "physics": np.linspace(10, 1, epochs),
        "penetration": np.zeros(epochs),
        "total": np.linspace(20, 2, epochs),
    }
    return RefinementResult(
        sequence=refined, initial=seq, hand_vertices=verts, hand_joints=joints,
        normal_force=normal, friction_force=friction, contact_prob=prob,
        contact_distance=np.zeros((T, N), np.float32), contact_z=0.002,
        net_force=np.tile([0.0, 0.0, 0.0], (T, 1)), hand_force=np.tile([0.0, 0.98, 0.0], (T, 1)),
        fd_force=np.zeros((T, 3)), energy_history=energy, z_per_epoch=np.geomspace(0.03, 0.002, epochs),
        config={}, seed=0, epochs_completed=epochs,
    )  # fmt: skip


def _validation(seq):
    import pandas as pd

    T = seq.num_frames
    com = seq.object_transl + [0.0, -0.001, 0.0]
    table = pd.DataFrame(
        {
            "frame": np.arange(T), "drift_m": np.linspace(0, 0.001, T), "rot_drift_rad": np.zeros(T),
            **{f"com_{a}_m": com[:, k] for k, a in enumerate("xyz")},
            **{f"ref_com_{a}_m": seq.object_transl[:, k] for k, a in enumerate("xyz")},
            **{f"hand_force_impulse_{a}_N": np.full(T, [0.0, 1.0, 0.0][k]) for k, a in enumerate("xyz")},
        }
    )  # fmt: skip
    return SimpleNamespace(per_frame=table, held=True, status="ok", max_translation_drift=0.001)


def _rows_per_frame(path, entity, component):
    """Number of instances of ``component`` per logged row of ``entity`` (temporal rows)."""
    from rerun.chunk import RrdReader

    counts = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.lstrip("/") != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        col = batch.column(component)
        counts += [0 if v is None else len(v) for v in col.to_pylist()]
    return counts


def test_full_recording_entities_and_rows(tmp_path):
    from hpr.record import record_grasp
    from hpr.recording_files import read_recording

    hand = make_tiny_hand_model()
    seq = _sequence()
    ref = _refinement(seq, hand)
    path = record_grasp(
        tmp_path / "r.rrd", sequence_initial=seq, refinement=ref, validation=_validation(seq), hand_model=hand
    )
    assert path.is_file()
    index = read_recording(path)
    T = seq.num_frames
    expected = [
        "world/object/initial", "world/object/refined", "world/object/simulated",
        "world/hand/initial", "world/hand/refined", "world/forces/normal", "world/forces/friction",
        "world/forces/net_learned", "world/forces/net_simulated", "world/forces/net_gt",
        "world/joints/initial", "world/joints/refined", "world/joints/gt",
        "plots/energy/physics", "plots/energy/total", "plots/z_mm",
        "plots/drift/translation_mm", "plots/drift/rotation_deg", "plots/force/learned_N", "plots/force/simulated_N",
    ]  # fmt: skip
    missing = [e for e in expected if e not in index]
    assert not missing, missing
    # A term that is zero in every epoch (weight off) is left out.
    assert "plots/energy/penetration" not in index
    # Static mesh once per object variant, with the object's faces.
    for kind in ("initial", "refined", "simulated"):
        item = index[f"world/object/{kind}"]
        assert item.static_rows == 1
        assert "Mesh3D:triangle_indices" in item.components
        assert item.rows["frame"] >= T  # one transform per frame (+ colours for refined)
    assert index["world/object/refined"].rows["frame"] == 2 * T  # transforms and contact colours
    assert "Mesh3D:vertex_colors" in index["world/object/refined"].components
    assert index["world/hand/refined"].rows["frame"] == T
    assert index["world/hand/refined"].static_rows == 1
    assert index["plots/energy/total"].rows == {"epoch": 5}
    assert index["plots/drift/translation_mm"].rows == {"frame": T}
    # Arrow counts: 3 normal forces above min_force per frame, 1 friction.
    assert _rows_per_frame(path, "world/forces/normal", "Arrows3D:vectors") == [3] * T
    assert _rows_per_frame(path, "world/forces/friction", "Arrows3D:vectors") == [1] * T
    assert _rows_per_frame(path, "world/hand/refined", "Mesh3D:vertex_positions") == [hand.num_vertices] * T
    assert _rows_per_frame(path, "world/object/refined", "Mesh3D:vertex_colors") == [seq.object.num_vertices] * T


def test_arrow_scale_and_origin(tmp_path):
    from rerun.chunk import RrdReader

    from hpr.record import RecordConfig, record_grasp

    hand = make_tiny_hand_model()
    seq = _sequence(num_frames=4)
    ref = _refinement(seq, hand, active=(2,))
    cfg = RecordConfig(force_scale=0.05)
    path = record_grasp(tmp_path / "r.rrd", sequence_initial=seq, refinement=ref, hand_model=hand, config=cfg)
    vectors, origins = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.lstrip("/") == "world/forces/normal" and not chunk.is_static:
            batch = chunk.to_record_batch().to_pydict()
            vectors += batch["Arrows3D:vectors"]
            origins += batch["Arrows3D:origins"]
    assert len(vectors) == 4
    np.testing.assert_allclose(np.asarray(vectors[0][0]), [0.0, 2.0 * 0.05, 0.0], atol=1e-7)
    # Origin: vertex 2 of the refined object at frame 0, in the world.
    from scipy.spatial.transform import Rotation

    r = ref.sequence
    want = Rotation.from_rotvec(r.object_rotvec[0]).apply(seq.object.vertices[2]) + r.object_transl[0]
    np.testing.assert_allclose(np.asarray(origins[0][0]), want, atol=1e-6)


def test_every_kth_frame_and_initial_only(tmp_path):
    from hpr.record import RecordConfig, record_grasp
    from hpr.recording_files import read_recording

    hand = make_tiny_hand_model()
    seq = _sequence(num_frames=9)
    index = read_recording(
        record_grasp(tmp_path / "a.rrd", sequence_initial=seq, hand_model=hand, config=RecordConfig(every=4))
    )
    assert index["world/hand/initial"].rows["frame"] == 3  # frames 0, 4, 8
    assert index["world/object/initial"].rows["frame"] == 3
    assert "world/object/refined" not in index and "world/forces/normal" not in index
    with pytest.raises(HprError, match="every"):
        record_grasp(tmp_path / "b.rrd", sequence_initial=seq, hand_model=hand, config=RecordConfig(every=0))


def test_failed_recording_leaves_no_file(tmp_path):
    from hpr.record import record_grasp

    hand = make_tiny_hand_model()
    seq = _sequence()
    ref = _refinement(seq, hand)
    ref.hand_vertices = ref.hand_vertices[:2]  # too few frames: fails midway
    with pytest.raises(IndexError):
        record_grasp(tmp_path / "r.rrd", sequence_initial=seq, refinement=ref, hand_model=hand)
    assert list(tmp_path.iterdir()) == []


def test_read_recording_rejects_bad_files(tmp_path):
    from hpr.recording_files import read_recording

    with pytest.raises(HprError, match="does not exist"):
        read_recording(tmp_path / "none.rrd")
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    with pytest.raises(HprError, match="empty.rrd"):
        read_recording(empty)
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"RRF2" + bytes(range(256)) * 4)
    with pytest.raises(HprError, match="junk.rrd"):
        read_recording(junk)


def test_contact_colours():
    from hpr.record import contact_colours

    c = contact_colours(np.array([0.0, 1.0, 0.5, math.nan, 2.0]))
    assert c.shape == (5, 4) and c.dtype == np.uint8
    assert tuple(c[0][:3]) != tuple(c[1][:3])
    assert c[1][0] > c[0][0] and c[1][1] < c[0][1]  # redder with probability
    np.testing.assert_array_equal(c[4], c[1])  # clipped
    np.testing.assert_array_equal(c[3], c[0])  # NaN drawn as no contact


def test_show_resolves_and_builds_commands(tmp_path, monkeypatch):
    from hpr import recording_files
    from hpr.record import RECORDING_NAME, record_grasp
    from hpr.recording_files import resolve_recording, show_recording, viewer_command

    hand = make_tiny_hand_model()
    grasp = tmp_path / "run" / "g"
    rrd = record_grasp(grasp / RECORDING_NAME, sequence_initial=_sequence(num_frames=3), hand_model=hand)
    assert resolve_recording(grasp) == rrd
    with pytest.raises(HprError, match="--record"):
        resolve_recording(tmp_path / "run")
    cmd = viewer_command(rrd, web=True, port=9191)
    assert cmd[-1] == str(rrd) and "--web-viewer" in cmd and "9191" in cmd and "127.0.0.1" in cmd
    assert "--web-viewer" not in viewer_command(rrd)

    calls = []
    monkeypatch.setattr(recording_files.subprocess, "call", lambda c: calls.append(c) or 0)
    assert show_recording(grasp, web=True) == 0
    assert calls and "--web-viewer" in calls[0] and calls[0][-1] == str(rrd)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if recording_files.sys.platform.startswith("linux"):
        with pytest.raises(HprError, match="--web"):
            show_recording(grasp)


def test_show_command_errors_are_one_line(tmp_path, capsys):
    from hpr.cli import main

    assert main(["show", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]


def test_simulated_orientation_from_quaternion_columns(tmp_path):
    """With sim_quat_* columns the simulated object turns; without, it keeps the refined turn."""
    from rerun.chunk import RrdReader
    from scipy.spatial.transform import Rotation

    from hpr.record import record_grasp

    hand = make_tiny_hand_model()
    seq = _sequence(num_frames=3)
    ref = _refinement(seq, hand)

    def simulated_quats(validation):
        path = record_grasp(
            tmp_path / "q.rrd", sequence_initial=seq, refinement=ref, validation=validation, hand_model=hand
        )
        out = []
        for chunk in RrdReader(path).stream():
            if chunk.entity_path.lstrip("/") == "world/object/simulated" and not chunk.is_static:
                out += chunk.to_record_batch().to_pydict()["Transform3D:quaternion"]
        return np.asarray([q[0] for q in out])

    plain = _validation(seq)
    np.testing.assert_allclose(
        simulated_quats(plain), Rotation.from_rotvec(ref.sequence.object_rotvec).as_quat(), atol=1e-6
    )
    turned = _validation(seq)
    q = Rotation.from_euler("z", [[0.0], [0.5], [1.0]]).as_quat()  # xyzw
    for k, a in enumerate("xyz"):
        turned.per_frame[f"sim_quat_{a}"] = q[:, k]
    turned.per_frame["sim_quat_w"] = q[:, 3]
    got = simulated_quats(turned)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", got, q)), 1.0, atol=1e-6)  # same rotation (up to sign)
