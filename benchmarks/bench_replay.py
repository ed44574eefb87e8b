"""Replay throughput of the MuJoCo validation stage (issue 5's speed criterion).

Builds one grasp of a YCB object by the built-in hand, a 400-frame (30 fps, 13.3 s)
trajectory, the scene (CoACD cached, not timed), and times :func:`validation.replay`
for each hand mode, reporting the real-time factor (simulated seconds per wall second),
tracking error and whether the object stayed held.

The grasp is an enveloping grasp made simply: the hand at its mean pose, palm up, the
object lowered onto it until the deepest hand vertex is ``--penetration`` inside
(1 mm); then each finger curls (flexion about the model's own joint axes, distal joints
at 2/3 of the proximal angle) until it too reaches that depth. Hand and object then
move together through lifts, sideways moves and +-30 deg turns about the vertical
(minimum-jerk segments). It loads the simulator like a real grasp (palm and five
fingers on a real scan) without needing the benchmark's grasp synthesis.

Usage (from the repository root)::

    python benchmarks/bench_replay.py --hand builtin --object 013_apple
    python benchmarks/bench_replay.py --hand tiny            # no built-in hand needed

The CoACD cache is ``$HPR_CACHE_DIR/coacd`` (or ``~/.cache/hpr/coacd``): the first
run of an object pays its decomposition once.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def load_hand(spec: str):
    from hpr.hand.loading import load_hand_model

    if spec == "tiny":
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from conftest import make_tiny_hand_model

        return make_tiny_hand_model()
    return load_hand_model(spec)


def load_object(name: str):
    from hpr.testing import box_object

    if name == "box":
        return box_object((0.06, 0.06, 0.06), mass=0.2, subdivisions=3)
    from hpr.objects.ycb import builtin_object

    return builtin_object(name)


def hand_trajectory(num_frames: int, fps: float):
    """(T, 3) wrist translations and (T, 3) yaw rotvecs (about +y): minimum-jerk legs."""
    from hpr.testing import minimum_jerk

    legs = [  # (position m, yaw deg) waypoints
        ((0.0, 0.0, 0.0), 0.0),
        ((0.0, 0.15, 0.0), 0.0),
        ((0.2, 0.15, 0.0), 30.0),
        ((0.2, 0.15, 0.1), -30.0),
        ((0.0, 0.05, 0.1), 0.0),
        ((0.0, 0.0, 0.0), 0.0),
    ]
    per = num_frames // (len(legs) - 1)
    pos, yaw = [], []
    for (p0, y0), (p1, y1) in zip(legs[:-1], legs[1:]):
        pos.append(minimum_jerk(per, p0, p1))
        yaw.append(minimum_jerk(per, (y0, 0, 0), (y1, 0, 0))[:, 0])
    pos, yaw = np.concatenate(pos), np.concatenate(yaw)
    pad = num_frames - len(pos)
    pos = np.concatenate([pos, np.repeat(pos[-1:], pad, 0)])
    yaw = np.concatenate([yaw, np.repeat(yaw[-1:], pad)])
    return pos, np.radians(yaw)


#: Native joints of each finger, proximal to distal, and each joint's share of the curl.
FINGER_CHAINS = {
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "pinky": (7, 8, 9),
    "ring": (10, 11, 12),
    "thumb": (13, 14, 15),
}
CURL_SHARE = (1.0, 1.0, 0.67)


def palm_carry_sequence(hand, obj, *, num_frames: int, fps: float, penetration: float):
    """A sequence in which the palm-up hand, fingers curled round ``obj``, carries it."""
    from scipy.spatial.transform import Rotation

    from hpr.data.sequence import Sequence
    from hpr.geometry.distances import MeshDistanceField
    from validation.hand_parts import pose_hand

    palm_up = Rotation.from_rotvec([np.pi, 0.0, 0.0])  # built-in hand: palm faces -y at rest
    base = Sequence(
        name=f"carry_{obj.name}",
        object=obj,
        object_rotvec=np.zeros((3, 3)),
        object_transl=np.zeros((3, 3)),
        hand_global_orient=np.tile(palm_up.as_rotvec(), (3, 1)),
        hand_transl=np.zeros((3, 3)),
        hand_pose=np.zeros(45),
        pose_space="axis_angle",
        flat_hand_mean=False,
        fps=fps,
    )
    posed = pose_hand(hand, base, np.array([0]))
    verts = posed.vertices[0]
    wrist_part = np.argmax(hand.weights, axis=1) == 0
    normals = hand_normals(verts, hand.f)
    palm = verts[wrist_part & (normals[:, 1] > 0.7)]
    centre = palm.mean(0) if len(palm) else verts.mean(0)
    # Lower the object (COM over the palm centre) until the deepest hand vertex is
    # `penetration` inside it.
    dist = MeshDistanceField(obj.vertices, obj.faces, close_holes=True)
    extent = float(np.ptp(obj.vertices, axis=0).max())

    def depth(height):
        t = np.array([centre[0], height, centre[2]]) - obj.center_of_mass
        return -dist.signed_by_trimesh(verts - t).min()

    lo, hi = centre[1] - extent, centre[1] + 2 * extent  # deep inside / clear above
    for _ in range(24):  # 0.3 m / 2^24: far below a micrometre
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if depth(mid) > penetration else (lo, mid)
    obj_t0 = np.array([centre[0], hi, centre[2]]) - obj.center_of_mass
    base = base.replace(hand_pose=curl_fingers(hand, base, dist, obj_t0, penetration))
    posed = pose_hand(hand, base, np.array([0]))

    pos, yaw = hand_trajectory(num_frames, fps)
    wrist = posed.joint_frames[0, 0, :3, 3]  # world wrist at frame 0 (hand_transl = 0)
    rots = Rotation.from_rotvec(np.c_[np.zeros_like(yaw), yaw, np.zeros_like(yaw)])
    hand_rot = rots * palm_up
    # The layer rotates about the rest wrist joint J0 then translates: choose the
    # translation that puts the wrist at wrist + pos after the yaw about the wrist.
    j0 = hand.J_regressor[0] @ hand.v_template
    hand_transl = wrist + pos - hand_rot.apply(j0)
    obj_rot = rots
    obj_transl = wrist + pos + rots.apply(obj_t0 - wrist)
    return base.replace(
        object_rotvec=obj_rot.as_rotvec(),
        object_transl=obj_transl,
        hand_global_orient=hand_rot.as_rotvec(),
        hand_transl=hand_transl,
        meta={"benchmark": "palm carry", "penetration_m": penetration},
    )


def curl_fingers(hand, base, dist, obj_t, penetration: float) -> np.ndarray:
    """(45,) axis-angle offsets: each finger flexed until it is ``penetration`` deep."""
    from validation.hand_parts import pose_hand

    owner = np.argmax(hand.weights, axis=1)
    pose = np.zeros(45)
    if hand.joint_axes is None:
        return pose
    flexion = hand.joint_axes[:, 0]  # (15, 3): each finger joint's flexion axis

    def curled(c, joints):
        out = pose.copy()
        for share, j in zip(CURL_SHARE, joints):
            out[3 * (j - 1) : 3 * j] += c * share * flexion[j - 1]
        return out

    def depth(c, joints):
        verts = pose_hand(hand, base.replace(hand_pose=curled(c, joints)), np.array([0])).vertices[0]
        mine = np.isin(owner, joints)
        return -dist.signed_by_trimesh(verts[mine] - obj_t).min()

    for joints in FINGER_CHAINS.values():
        hi = 1.6  # rad of proximal flexion at most
        if depth(0.0, joints) >= penetration or depth(hi, joints) < penetration:
            continue  # already touching, or never reaches the object
        lo = 0.0
        for _ in range(16):  # 1.6 rad / 2^16: 0.001 deg
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if depth(mid, joints) < penetration else (lo, mid)
        pose = curled(lo, joints)
    return pose


def hand_normals(verts, faces):
    import trimesh

    return np.asarray(trimesh.Trimesh(verts, faces, process=False).vertex_normals)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hand", default="builtin", help="builtin, a hand model file, or 'tiny' (test model)")
    p.add_argument("--object", default="013_apple", help="a bundled YCB object name, or 'box'")
    p.add_argument("--frames", type=int, default=400)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--penetration", type=float, default=0.001, help="grasp penetration, m")
    p.add_argument("--modes", nargs="+", default=["rigid", "articulated"])
    p.add_argument("--repeats", type=int, default=3, help="replays per mode (best and median reported)")
    p.add_argument("--timestep", type=float, default=0.002)
    p.add_argument("--threshold", type=float, default=0.05, help="CoACD threshold")
    p.add_argument("--preview", action="store_true", help="CoACD preview settings")
    args = p.parse_args(argv)

    import mujoco

    from validation.replay import ReplayConfig, replay, static_hold_test
    from validation.scene import SceneConfig, build_scene

    hand = load_hand(args.hand)
    obj = load_object(args.object)
    seq = palm_carry_sequence(hand, obj, num_frames=args.frames, fps=args.fps, penetration=args.penetration)
    print(f"# replay benchmark: {args.hand} hand, {obj.name} ({obj.num_vertices} vertices, {obj.mass * 1e3:.0f} g), "
          f"{seq.num_frames} frames at {seq.fps:g} fps ({(seq.num_frames - 1) / seq.fps:.2f} s), "
          f"dt {args.timestep * 1e3:g} ms, "
          f"mujoco {mujoco.__version__}")  # fmt: skip
    print()
    print(
        "| mode | bodies | hulls (obj/hand) | build s | replay wall s (best / median) "
        "| real-time factor wall (best / median) | real-time factor CPU (best) | steps/s (best) | held "
        "| max drift mm | max rot deg | tracking max / mean mm | contacts/frame | static cm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mode in args.modes:
        cfg = SceneConfig(
            hand_mode=mode, timestep=args.timestep, coacd_threshold=args.threshold, coacd_preview=args.preview
        )
        t0 = time.perf_counter()
        scene = build_scene(seq, hand, cfg)
        build = time.perf_counter() - t0
        from validation.hand_parts import pose_hand

        posed = pose_hand(hand, seq)
        walls, cpus, res = [], [], None
        for _ in range(args.repeats):
            res = replay(scene, seq, ReplayConfig(), posed=posed)
            walls.append(res.wall_seconds)
            cpus.append(res.cpu_seconds)
        walls, cpus = np.array(walls), np.array(cpus)
        sim = res.sim_seconds
        st = static_hold_test(scene, seq, posed=posed)
        hand_hulls = sum(len(pt.pieces) for pt in scene.parts)
        ncon = np.mean([c.depth.size for c in res.contacts])
        print(
            f"| {mode} | {len(scene.hand_body_ids)} | {len(scene.object_hulls)}/{hand_hulls} | {build:.1f} | "
            f"{walls.min():.3f} / {np.median(walls):.3f} | {sim / walls.min():.1f} / {sim / np.median(walls):.1f} | "
            f"{sim / cpus.min():.1f} | {res.steps / walls.min():.0f} | {res.held} | "
            f"{res.translation_drift.max() * 1e3:.2f} | {np.degrees(res.rotation_drift.max()):.2f} | "
            f"{res.tracking_error.max() * 1e3:.2f} / {res.tracking_error.mean() * 1e3:.2f} | "
            f"{ncon:.1f} | {st.displacement * 100:.3f} |"
        )
        sys.stdout.flush()
    print()
    print(f"object collision fidelity: {scene.object_fidelity_m * 1e3:.2f} mm max, "
          f"{scene.object_fidelity_p95_m * 1e3:.2f} mm p95 ({scene.decomposition_method}, threshold {args.threshold}); "
          f"hand hull bulge {scene.hand_fidelity_m * 1e3:.2f} mm max")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
