"""Replay a sequence in its scene: the hand follows the poses, the object is free.

The hand's mocap targets follow the sequence's per-frame poses, interpolated to the
simulation step (positions by cubic spline or linearly, rotations by slerp). The
object starts at its frame-0 pose with the trajectory's initial velocity, then moves
only under gravity and the hand's contacts (read by :mod:`validation.contacts`). Per
frame this records the simulated object pose, its drift from the trajectory, the
contacts (position, world force on the object) and two estimates of the net hand
force (N, world frame, hand on object):

- ``hand_force``: the sum of hand-object contact forces at the frame's instant;
- ``hand_force_impulse``: ``m (v_com(i+1) - v_com(i-1)) / (t(i+1) - t(i-1)) - m g``
  (one-sided at the ends). The hand is the only thing besides gravity acting on the
  object, so this is the exact time average of the contact forces around the frame,
  free of a stiff grasp's step-to-step chatter, and comparable with forces from finite
  differences of a trajectory (the refiner's physics term).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from hpr.errors import HprError
from hpr.geometry.rotations import (
    axis_angle_to_matrix_np,
    matrix_to_quat_wxyz_np,
    quat_multiply_np,
    quat_wxyz_to_matrix_np,
    slerp_wxyz_np,
)
from validation.contacts import ContactReader, FrameContacts
from validation.pair_filter import Stepper
from validation.sim_warnings import blew_up


@dataclass
class ReplayConfig:
    """How a sequence is replayed and judged.

    Attributes
    ----------
    timestep : float or None
        Simulation step, seconds; None: the scene's (2 ms by default).
    interpolation : {"cubic", "linear"}
        Position interpolation between frames (rotations always slerp).
    hold_translation : float
        Held means the object's centre of mass stays within this distance of the
        trajectory's for the whole sequence, metres (DexGraspBench: 5 cm).
    hold_rotation : float
        ... and its orientation within this angle, radians (DexGraspBench: 15 deg).
    static_duration : float
        Length of the static hold test, seconds (ObMan-style: hand frozen at frame 0).
    initial_velocity : bool
        Start the object (and the hand) with the trajectory's velocity at frame 0.
    contact_radius : float
        Simulated contact map: object vertices within this distance of a simulated
        contact point are candidates, metres (a contact point stands for a patch).
    contact_gap : float
        ... and a candidate is in contact if it lies within this distance of (or inside)
        the hull of a hand geom touching the object in that frame, metres.
    max_initial_penetration : float
        A hand starting deeper than this inside the object (in the simulator's
        geometry) is reported as failed without simulating, metres
        (DexGraspBench counts over 1 cm as failure).
    force_estimate : {"impulse", "contacts"}
        Which net hand force (module docstring) force agreement uses.
    pair_margin : float or None
        Collision culling (:mod:`validation.pair_filter`): only hand-object hull pairs
        closer than this at frame 0 are checked; each pair left out keeps a budget (its
        distance less half the margin), and once the object has moved that far relative
        to the pair's hand body the replay continues with every pair. Exact (same
        contacts). None: off. Default 6 mm: a held grasp slips less than that, so it
        stays culled, while a much wider margin keeps almost every pair of a hand
        wrapped round a handle (speeds: ``reports/replay_speed.md``).
    target_lead : float or None
        Seconds by which the mocap targets run ahead of the poses. A weld pulls its
        body towards a mocap target whose velocity MuJoCo takes as zero, so its damping
        holds a moving body back by ``2 d tau zeta^2`` times its velocity (solref
        ``(tau, zeta)``, impedance ``d``): 10 ms, 1.3 mm at 0.14 m/s. Leading the
        targets by that much cancels the lag. None: computed from the scene's welds
        (less one step, which the replay loop's ordering already leads by).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"timestep": "(0, inf)", "target_lead": "any"}

    timestep: float | None = None
    interpolation: Literal["cubic", "linear"] = "cubic"
    hold_translation: float = 0.05
    hold_rotation: float = math.radians(15.0)
    static_duration: float = 1.0
    initial_velocity: bool = True
    contact_radius: float = 0.015
    contact_gap: float = 0.002
    max_initial_penetration: float = 0.01
    force_estimate: Literal["impulse", "contacts"] = "impulse"
    target_lead: float | None = None
    pair_margin: float | None = 0.006


@dataclass
class ReplayResult:
    """What one replay recorded; arrays have one row per sequence frame (T).

    Attributes
    ----------
    frame : (T,) int
    time : (T,) float
        Simulation time of each record, seconds (the step nearest to frame / fps).
    object_pos, object_quat : (T, 3), (T, 4) float
        Simulated object frame origin (m) and orientation (w-first quaternion).
    object_com, reference_com : (T, 3) float
        Simulated and reference centre of mass, world, metres.
    translation_drift : (T,) float
        Distance between them, metres.
    rotation_drift : (T,) float
        Angle between simulated and reference orientation, radians.
    hand_force : (T, 3) float
        Sum of hand-object contact forces on the object at the frame, N.
    hand_force_impulse : (T, 3) float
        Impulse-averaged net hand force around the frame, N.
    contacts : list of FrameContacts
    tracking_error : (T,) float
        Largest distance of a simulated hand joint from its target, metres.
    penetration : (T,) float
        Deepest hand-object contact in the simulator, metres (0 without contact).
    held : bool
    drop_time : float or None
        First time the drift left the thresholds, seconds.
    initial_kick : float
        ``|F_hand(0) - m (a_ref - g)| / (m |g|)``: the first step's hand force less the
        trajectory's need, in object weights (NaN without gravity; :func:`initial_kick`).
    warnings : dict of str to int
        MuJoCo warnings raised during the replay (name: count).
    full_collision_from : float or None
        Time the replay stopped culling hull pairs (the object moved relative to the
        hand); None if culling held to the end or was off.
    steps : int
    wall_seconds : float
        Time of the replay loop including interpolation and readout.
    cpu_seconds : float
        Process CPU time of the same (steadier than wall time on a shared machine).
    sim_seconds : float
    """

    frame: np.ndarray
    time: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    object_com: np.ndarray
    reference_com: np.ndarray
    translation_drift: np.ndarray
    rotation_drift: np.ndarray
    hand_force: np.ndarray
    hand_force_impulse: np.ndarray
    contacts: list[FrameContacts]
    tracking_error: np.ndarray
    penetration: np.ndarray
    held: bool
    drop_time: float | None
    initial_kick: float = float("nan")
    warnings: dict[str, int] = field(default_factory=dict)
    full_collision_from: float | None = None
    steps: int = 0
    wall_seconds: float = 0.0
    cpu_seconds: float = 0.0
    sim_seconds: float = 0.0

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    @property
    def stable(self) -> bool:
        """False if MuJoCo reported bad accelerations/positions/velocities (a blow-up)."""
        return not blew_up(self.warnings)


@dataclass
class StaticHoldResult:
    """The static hold test (hand frozen at frame 0, object released at rest).

    Attributes
    ----------
    displacement : float
        Distance the object's centre of mass moved, metres.
    rotation : float
        Angle it turned, radians.
    duration : float
        Seconds simulated.
    displacement_100_steps : float
        Centre-of-mass displacement after the first 100 steps, metres (DeepSimHO's SD
        counts 100 MuJoCo steps; hpr's steps are ``ReplayConfig``'s, so compare the
        step length too). The end of the test if it is shorter.
    warnings : dict of str to int
    """

    displacement: float
    rotation: float
    duration: float
    displacement_100_steps: float = float("nan")
    warnings: dict[str, int] = field(default_factory=dict)


@dataclass
class Trajectory:
    """Interpolated targets at every simulation step (k = 0..n)."""

    times: np.ndarray  # (n+1,)
    body_pos: np.ndarray  # (n+1, H, 3) where each hand body should be
    body_quat: np.ndarray  # (n+1, H, 4) w-first
    mocap_pos: np.ndarray  # (n+1, H, 3) where its target is put (led, see target_lead)
    mocap_quat: np.ndarray  # (n+1, H, 4)
    body_linvel0: np.ndarray  # (H, 3) world
    body_angvel0: np.ndarray  # (H, 3) world
    object_pos: np.ndarray  # (n+1, 3)
    object_rot: object  # scipy Rotation of n+1
    object_linvel0: np.ndarray  # (3,)
    object_angvel0: np.ndarray  # (3,) world


def weld_lead(model) -> float:
    """Steady lag of a welded body behind a moving mocap target, seconds.

    MuJoCo's reference acceleration for a soft constraint is ``-b v - k r`` with
    ``b = 2 / (d_max tau)`` and ``k = 1 / (d_max^2 tau^2 zeta^2)`` (solref ``(tau, zeta)``,
    solimp's ``d_max``); a target moving at constant velocity ``v`` with zero velocity
    in the constraint (mocap) is followed at ``r = b v / k = 2 d_max tau zeta^2 v``.
    """
    if model.neq == 0:
        return 0.0
    tau, zeta = float(model.eq_solref[0, 0]), float(model.eq_solref[0, 1])
    if tau <= 0:
        return 0.0  # direct stiffness/damping form: no simple lead
    tau = max(tau, 2.0 * float(model.opt.timestep))  # MuJoCo's own clamp
    d_max = float(model.eq_solimp[0, 1])
    return 2.0 * d_max * tau * zeta * zeta


def timestep_of(scene, config: ReplayConfig) -> float:
    dt = float(config.timestep) if config.timestep is not None else float(scene.model.opt.timestep)
    if not (0 < dt <= 0.01):
        raise HprError(f"replay.timestep must be in (0, 0.01] s, not {dt}")
    return dt


def interpolate(scene, sequence, posed, config: ReplayConfig) -> Trajectory:
    """Interpolate object and hand-target poses to every simulation step.

    Parameters
    ----------
    scene : Scene
    sequence : hpr.data.Sequence
    posed : PosedHandFrames
        The hand layer's output for every frame (:func:`validation.hand_parts.pose_hand`).
    config : ReplayConfig
    """
    from scipy.interpolate import CubicSpline, interp1d
    from scipy.spatial.transform import Rotation, Slerp

    dt = timestep_of(scene, config)
    frames = sequence.num_frames
    t_frames = np.arange(frames) / sequence.fps
    n = int(round(t_frames[-1] / dt))
    times = np.arange(n + 1) * dt
    times[-1] = min(times[-1], t_frames[-1])
    h = min(dt, t_frames[-1])

    def positions(values):  # (T, ...) -> callable of times
        flat = values.reshape(frames, -1)
        if config.interpolation == "cubic" and frames >= 4:
            return CubicSpline(t_frames, flat, axis=0)
        if config.interpolation not in ("cubic", "linear"):
            raise HprError(f"replay.interpolation must be 'cubic' or 'linear', not {config.interpolation!r}")
        return interp1d(t_frames, flat, axis=0, assume_sorted=True)

    def slerp(mats):
        return Slerp(t_frames, Rotation.from_matrix(mats))

    # Hand targets: each body follows the world frame of its frame joint.
    fj = scene.body_frame_joint
    tgt_pos = posed.joint_frames[:, fj][:, :, :3, 3]  # (T, H, 3); one fancy index keeps axis order
    pos_f = positions(tgt_pos)
    # The loop already sets the targets of step k before stepping from k - 1: one step
    # of the lead is built in.
    lead = max(weld_lead(scene.model) - dt, 0.0) if config.target_lead is None else float(config.target_lead)
    led = np.minimum(times + lead, t_frames[-1])
    body_pos = pos_f(times).reshape(n + 1, len(fj), 3)
    mocap_pos = pos_f(led).reshape(n + 1, len(fj), 3) if lead > 0 else body_pos
    # Every body at once: one scipy Slerp per body cost a quarter of an articulated replay.
    frame_quat = matrix_to_quat_wxyz_np(posed.joint_frames[:, fj, :3, :3])  # (T, H, 4)
    body_quat = slerp_wxyz_np(frame_quat, t_frames, times)
    mocap_quat = slerp_wxyz_np(frame_quat, t_frames, led) if lead > 0 else body_quat
    first = slerp_wxyz_np(frame_quat, t_frames, np.array([0.0, h]))  # (2, H, 4)
    turn = quat_multiply_np(first[1], first[0] * np.array([1.0, -1.0, -1.0, -1.0]))  # world-frame increment
    angvel0 = Rotation.from_quat(turn[:, [1, 2, 3, 0]]).as_rotvec() / h
    linvel0 = (pos_f(np.array([h])) - pos_f(np.array([0.0]))).reshape(len(fj), 3) / h

    obj_f = positions(sequence.object_transl)
    obj_pos = obj_f(times).reshape(n + 1, 3)
    obj_s = slerp(axis_angle_to_matrix_np(sequence.object_rotvec))
    obj_rot = obj_s(times)
    obj_lin0 = (obj_f(np.array([h])) - obj_f(np.array([0.0]))).reshape(3) / h
    obj_ang0 = (obj_s([h]) * obj_s([0.0]).inv()).as_rotvec()[0] / h
    return Trajectory(
        times=times,
        body_pos=body_pos,
        body_quat=body_quat,
        mocap_pos=mocap_pos,
        mocap_quat=mocap_quat,
        body_linvel0=linvel0,
        body_angvel0=angvel0,
        object_pos=obj_pos,
        object_rot=obj_rot,
        object_linvel0=obj_lin0,
        object_angvel0=obj_ang0,
    )


def _set_initial_state(scene, data, traj: Trajectory, with_velocity: bool) -> None:
    """Object and hand bodies at their step-0 poses (and velocities)."""
    import mujoco

    q0 = traj.object_rot[0].as_quat()[[3, 0, 1, 2]]
    oq, ov = scene.object_qpos_adr, scene.object_dof_adr
    data.qpos[oq : oq + 3] = traj.object_pos[0]
    data.qpos[oq + 3 : oq + 7] = q0
    data.qvel[ov : ov + 6] = 0.0
    if with_velocity:
        rot0 = traj.object_rot[0].as_matrix()
        data.qvel[ov : ov + 3] = traj.object_linvel0
        # A free joint's angular velocity is in the body's local frame.
        data.qvel[ov + 3 : ov + 6] = rot0.T @ traj.object_angvel0
    for b in range(len(scene.hand_body_ids)):
        qa, da = scene.hand_qpos_adr[b], scene.hand_dof_adr[b]
        data.qpos[qa : qa + 3] = traj.body_pos[0, b]
        data.qpos[qa + 3 : qa + 7] = traj.body_quat[0, b]
        data.qvel[da : da + 6] = 0.0
        if with_velocity:
            rot = quat_wxyz_to_matrix_np(traj.body_quat[0, b])
            data.qvel[da : da + 3] = traj.body_linvel0[b]
            data.qvel[da + 3 : da + 6] = rot.T @ traj.body_angvel0[b]
    data.mocap_pos[scene.mocap_ids] = traj.mocap_pos[0]
    data.mocap_quat[scene.mocap_ids] = traj.mocap_quat[0]
    mujoco.mj_forward(scene.model, data)


def initial_data(scene, sequence, posed=None, config: ReplayConfig | None = None, *, with_velocity: bool = False):
    """A ``mujoco.MjData`` of the scene at the sequence's frame 0 (derived quantities computed).

    ``with_velocity``: hand and object move with the trajectory's frame-0 velocity, as
    a replay with ``ReplayConfig.initial_velocity`` starts.
    """
    from validation.hand_parts import pose_hand

    config = config or ReplayConfig()
    posed = posed if posed is not None else pose_hand(scene.hand, sequence, np.arange(sequence.num_frames))
    data = scene.make_data()
    _set_initial_state(scene, data, interpolate(scene, sequence, posed, config), with_velocity)
    return data


def initial_penetration(scene, sequence, posed=None, config: ReplayConfig | None = None) -> float:
    """Deepest hand-object penetration at frame 0 in the simulator's geometry, metres."""
    data = initial_data(scene, sequence, posed, config)
    _, _, depth = ContactReader(scene).read(data)
    return float(depth.max()) if depth.size else 0.0


def replay(scene, sequence, config: ReplayConfig | None = None, *, posed=None) -> ReplayResult:
    """Simulate the sequence: hand driven along its poses, object free.

    Parameters
    ----------
    scene : Scene
        From :func:`validation.scene.build_scene` for this sequence.
    sequence : hpr.data.Sequence
    config : ReplayConfig, optional
    posed : PosedHandFrames, optional
        The hand layer's output for every frame, if already computed.

    Returns
    -------
    ReplayResult

    Notes
    -----
    Sets ``scene.model.opt.timestep`` to the replay's step.
    """
    import mujoco
    from scipy.spatial.transform import Rotation

    from validation.hand_parts import pose_hand

    config = config or ReplayConfig()
    start, cpu_start = time.perf_counter(), time.process_time()
    posed = posed if posed is not None else pose_hand(scene.hand, sequence)
    model = scene.model
    dt = timestep_of(scene, config)
    model.opt.timestep = dt
    traj = interpolate(scene, sequence, posed, config)
    n = traj.times.size - 1
    frames = sequence.num_frames
    record_step = np.minimum(np.round(np.arange(frames) / sequence.fps / dt).astype(np.int64), n)
    record_at = np.full(n + 1, -1, dtype=np.int64)
    record_at[record_step] = np.arange(frames)

    data = mujoco.MjData(model)
    _set_initial_state(scene, data, traj, config.initial_velocity)
    reader = ContactReader(scene)
    oid = scene.object_body_id
    hand_ids = scene.hand_body_ids
    mocap = scene.mocap_ids
    joints = np.flatnonzero(scene.joint_body >= 0)
    j_body = scene.joint_body[joints]
    j_off = scene.joint_offsets[joints, :3, 3]  # (J, 3) joint origin in its body's frame
    mass = float(model.body_mass[oid])
    com_local = model.body_ipos[oid].copy()

    obj_pos = np.zeros((frames, 3))
    obj_quat = np.zeros((frames, 4))
    obj_com = np.zeros((frames, 3))
    com_vel = np.zeros((frames, 3))
    force = np.zeros((frames, 3))
    penetration = np.zeros(frames)
    hand_pos = np.zeros((frames, len(hand_ids), 3))
    hand_mat = np.zeros((frames, len(hand_ids), 9))
    contacts: list[FrameContacts] = [None] * frames  # type: ignore[list-item]

    def record(i: int, data) -> None:
        # Called right after mj_step: qpos/qvel are already advanced, but every derived
        # quantity (poses, velocities, contacts, constraint forces) still describes the
        # state before the step together with the targets that step used, i.e. exactly
        # the forces that acted. So frame i is read from the step that starts at it.
        obj_pos[i] = data.xpos[oid]
        obj_quat[i] = data.xquat[oid]
        rot = data.xmat[oid].reshape(3, 3)
        obj_com[i] = data.xipos[oid]
        # cvel's linear part is the velocity at the body's subtree centre of mass,
        # which for a free body without children is its own centre of mass.
        com_vel[i] = data.cvel[oid, 3:]
        pos, f, depth, hg = reader.read_all(data)
        force[i] = f.sum(axis=0) if f.size else 0.0
        penetration[i] = depth.max() if depth.size else 0.0
        contacts[i] = FrameContacts(
            pos, (pos - obj_pos[i]) @ rot, f, depth,
            hand_geoms=hg, hand_geom_pos=data.geom_xpos[hg].copy(),
            hand_geom_mat=data.geom_xmat[hg].reshape(-1, 3, 3).copy(),
            object_pos=obj_pos[i].copy(), object_mat=rot.copy(),
        )  # fmt: skip
        hand_pos[i] = data.xpos[hand_ids]
        hand_mat[i] = data.xmat[hand_ids]

    body_pos, body_quat = traj.mocap_pos, traj.mocap_quat
    sim = Stepper(scene, data, margin=config.pair_margin)
    if np.array_equal(mocap, np.arange(model.nmocap)):
        mocap = slice(None)  # plain slice assignment is the cheapest per step
    for k in range(1, n + 1):
        d = sim.data
        d.mocap_pos[mocap] = body_pos[k]
        d.mocap_quat[mocap] = body_quat[k]
        sim.step()
        i = record_at[k - 1]
        if i >= 0:
            record(int(i), sim.data)
    if record_at[n] >= 0:
        # The last state starts no step: compute its derived quantities directly.
        mujoco.mj_forward(sim.model, sim.data)
        record(int(record_at[n]), sim.data)
    warnings = sim.warnings()

    # Reference at the recorded instants (the step times, within dt/2 of the frames).
    k_rec = record_step
    ref_rot = traj.object_rot[k_rec]
    ref_com = traj.object_pos[k_rec] + ref_rot.apply(com_local)
    sim_rot = Rotation.from_quat(obj_quat[:, [1, 2, 3, 0]])
    rot_drift = (sim_rot * ref_rot.inv()).magnitude()
    drift = np.linalg.norm(obj_com - ref_com, axis=1)
    if not np.all(np.isfinite(obj_com)):
        drift = np.where(np.isfinite(drift), drift, np.inf)
    out = (drift > config.hold_translation) | (rot_drift > config.hold_rotation) | ~np.isfinite(rot_drift)
    times = traj.times[k_rec]
    drop_time = float(times[np.argmax(out)]) if out.any() else None
    unstable = blew_up(warnings)
    held = drop_time is None and not unstable

    # Tracking: simulated joint origins against the same points on the targets.
    tm = Rotation.from_quat(traj.body_quat[k_rec][:, j_body].reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix()
    tm = tm.reshape(frames, len(j_body), 3, 3)
    sim_j = hand_pos[:, j_body] + np.einsum("tnij,nj->tni", hand_mat[:, j_body].reshape(frames, -1, 3, 3), j_off)
    tgt_j = traj.body_pos[k_rec][:, j_body] + np.einsum("tnij,nj->tni", tm, j_off)
    tracking = np.linalg.norm(sim_j - tgt_j, axis=2).max(axis=1)

    gravity = np.asarray(model.opt.gravity, dtype=np.float64)
    impulse = np.zeros((frames, 3))
    lo = np.maximum(np.arange(frames) - 1, 0)
    hi = np.minimum(np.arange(frames) + 1, frames - 1)
    span = times[hi] - times[lo]
    ok = span > 0
    impulse[ok] = mass * (com_vel[hi[ok]] - com_vel[lo[ok]]) / span[ok, None] - mass * gravity
    impulse[~ok] = force[~ok]
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return ReplayResult(
        frame=np.arange(frames),
        time=times,
        object_pos=obj_pos,
        object_quat=obj_quat,
        object_com=obj_com,
        reference_com=ref_com,
        translation_drift=drift,
        rotation_drift=rot_drift,
        hand_force=force,
        hand_force_impulse=impulse,
        contacts=contacts,
        tracking_error=tracking,
        penetration=penetration,
        held=held,
        drop_time=drop_time,
        initial_kick=initial_kick(force[0], ref_com, times, mass, gravity),
        warnings=warnings,
        full_collision_from=sim.switched_at,
        steps=n,
        wall_seconds=wall,
        cpu_seconds=cpu,
        sim_seconds=float(traj.times[-1]),
    )


def initial_kick(force0: np.ndarray, reference_com: np.ndarray, times: np.ndarray, mass: float, gravity) -> float:
    """:attr:`ReplayResult.initial_kick`; ``a_ref`` by finite differences of the first
    three records ((T, 3) m at (T,) s; zero if shorter). Unbalanced hull overlaps throw
    an object out at once: on benchmark v2 the ground truth starts at 0.01 to 5.4, refined
    grasps that dropped at once at 7.6 to 24 (``reports/refine_diagnosis.md``)."""
    gravity = np.asarray(gravity, dtype=np.float64)
    weight = mass * float(np.linalg.norm(gravity))
    if not weight > 0:
        return float("nan")
    accel = np.zeros(3)
    if times.size >= 3 and times[2] > times[1] > times[0]:
        v01, v12 = np.diff(reference_com[:3], axis=0) / np.diff(times[:3])[:, None]
        accel = (v12 - v01) / (0.5 * (times[2] - times[0]))
    return float(np.linalg.norm(np.asarray(force0) - mass * (accel - gravity)) / weight)


def static_hold_test(scene, sequence, config: ReplayConfig | None = None, *, posed=None) -> StaticHoldResult:
    """Freeze the hand at frame 0, release the object at rest, simulate, measure.

    ObMan's "simulation displacement" counterpart: the displacement of the object's
    centre of mass after ``config.static_duration`` seconds under the sequence's
    gravity (ObMan reports it in cm; hpr's result rows do too).

    Parameters
    ----------
    scene : Scene
    sequence : hpr.data.Sequence
    config : ReplayConfig, optional
    posed : PosedHandFrames, optional
    """
    import mujoco
    from scipy.spatial.transform import Rotation

    from validation.hand_parts import pose_hand

    config = config or ReplayConfig()
    posed = posed if posed is not None else pose_hand(scene.hand, sequence)
    dt = timestep_of(scene, config)
    scene.model.opt.timestep = dt
    traj = interpolate(scene, sequence, posed, config)
    data = mujoco.MjData(scene.model)
    _set_initial_state(scene, data, traj, with_velocity=False)
    oid = scene.object_body_id
    com0 = data.xipos[oid].copy()
    q0 = data.xquat[oid].copy()
    steps = max(1, int(round(config.static_duration / dt)))

    sim = Stepper(scene, data, margin=config.pair_margin)
    after_100 = float("nan")
    for k in range(steps):
        sim.step()
        if k + 1 == min(100, steps):
            mujoco.mj_forward(sim.model, sim.data)  # positions of this state (mj_step leaves the previous one's)
            after_100 = float(np.linalg.norm(sim.data.xipos[oid] - com0))
    mujoco.mj_forward(sim.model, sim.data)  # xipos of the final state, not the one before
    com1 = sim.data.xipos[oid]
    q1 = sim.data.xquat[oid]
    r = Rotation.from_quat(q1[[1, 2, 3, 0]]) * Rotation.from_quat(q0[[1, 2, 3, 0]]).inv()
    disp = float(np.linalg.norm(com1 - com0))
    return StaticHoldResult(
        displacement=disp if np.isfinite(disp) else float("inf"),
        rotation=float(r.magnitude()),
        duration=steps * dt,
        displacement_100_steps=after_100 if np.isfinite(after_100) else float("inf"),
        warnings=sim.warnings(),
    )
