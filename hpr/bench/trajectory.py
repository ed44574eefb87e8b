"""Smooth, human-like 6-DoF object trajectories for the benchmark.

A trajectory is a chain of rest-to-rest **minimum-jerk** segments between random
waypoints, the model of human point-to-point arm movements of Flash and Hogan
(J. Neurosci. 5(7), 1985). Along a segment of duration ``D`` from pose ``a`` to pose
``b`` the progress is

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,    tau = (t - t_a) / D in [0, 1],

so velocity and acceleration vanish at both ends (segments join with C^2 continuity)
and peak at ``max s' = 15/8`` (tau = 1/2) and ``max |s''| = 10 / sqrt(3)``
(tau = (3 -+ sqrt 3) / 6). The pivot point (by default the object origin; pass the
centre of mass to bound the accelerations the grasp must transmit) moves on the
straight line ``p(t) = p_a + s (p_b - p_a)``, and the orientation on the SO(3)
geodesic ``R(t) = R_a exp(s [phi]x)`` with ``phi = log(R_a^T R_b)``. Both share the
timing, so the object translates and rotates together. The derivatives are analytic:

    v = (p_b - p_a) s' / D,          a = (p_b - p_a) s'' / D^2,
    omega = R_a phi s' / D,          alpha = R_a phi s'' / D^2     (world frame).

Each segment's duration is the shortest that respects every limit of
:class:`TrajectoryConfig` (target peak speed drawn in ``peak_speed_range``, maximum
acceleration, angular speed and angular acceleration), and never under
``min_segment_duration``. The world is Y-up (gravity along -y, as in the paper);
waypoints lie in a cube of ``workspace_size`` around ``workspace_center``; the
orientation stays within ``max_tilt_deg`` of the start. Sampling is at ``fps``.
A draw whose sampled peak speed falls outside the target range is redrawn from the
same random stream, so the result is deterministic per seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from hpr.errors import HprError, require_finite

#: Peak of the minimum-jerk profile's first derivative, at tau = 1/2.
PEAK_SPEED_FACTOR = 15.0 / 8.0
#: Peak of the absolute second derivative, at tau = (3 -+ sqrt 3) / 6.
PEAK_ACCEL_FACTOR = 10.0 / np.sqrt(3.0)


@dataclass
class TrajectoryConfig:
    """Limits and ranges of the trajectory generator (SI units).

    Attributes
    ----------
    fps : float
        Frames per second of the sampled trajectory (ContactPose: 30).
    workspace_center : tuple of 3 float
        Centre of the waypoint cube, metres, Y up (about table height in front of a
        seated person).
    workspace_size : float
        Edge of the waypoint cube, metres.
    min_step : float
        Smallest distance between consecutive waypoints, metres.
    peak_speed_range : tuple of 2 float
        Target peak speed of each segment is drawn uniformly here, m/s.
    max_acceleration : float
        Bound on the pivot's acceleration, m/s^2.
    max_tilt_deg : float
        Orientation waypoints stay within this angle of the start orientation.
    min_rotation_deg : float
        Smallest rotation of a segment, degrees, so every trajectory rotates.
    max_angular_speed : float
        rad/s.
    max_angular_acceleration : float
        rad/s^2.
    min_segment_duration : float
        Seconds.
    initial_rest : float
        Seconds at rest before the first segment (the trajectory starts at rest).
    pause_range : tuple of 2 float
        Rest between segments drawn uniformly here, seconds.
    max_attempts : int
        Redraws allowed before giving up.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "fps": "(0, inf)",
        "workspace_center": "any",
        "workspace_size": "(0, inf)",
        "max_attempts": "[1, inf)",
        "min_segment_duration": "(0, inf)",
    }

    fps: float = 30.0
    workspace_center: tuple[float, float, float] = (0.0, 1.0, 0.4)
    workspace_size: float = 0.5
    min_step: float = 0.1
    peak_speed_range: tuple[float, float] = (0.3, 1.0)
    max_acceleration: float = 5.0
    max_tilt_deg: float = 50.0
    min_rotation_deg: float = 10.0
    max_angular_speed: float = 3.0
    max_angular_acceleration: float = 20.0
    min_segment_duration: float = 0.5
    initial_rest: float = 0.3
    pause_range: tuple[float, float] = (0.0, 0.3)
    max_attempts: int = 50


@dataclass
class Trajectory:
    """A sampled object trajectory with its analytic derivatives (world frame, SI).

    Attributes
    ----------
    rotvec : (T, 3) float
        Object-to-world rotation per frame (axis-angle).
    transl : (T, 3) float
        Object-to-world translation per frame (the object origin), metres.
    position : (T, 3) float
        World position of the pivot, metres.
    velocity, acceleration : (T, 3) float
        Of the pivot, m/s and m/s^2.
    angular_velocity, angular_acceleration : (T, 3) float
        World frame, rad/s and rad/s^2.
    pivot : (3,) float
        The pivot in the object frame.
    fps : float
    segment_times : (K, 2) float
        Start and end time of each motion segment, seconds.
    seed : int
    """

    rotvec: np.ndarray
    transl: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray
    pivot: np.ndarray
    fps: float
    segment_times: np.ndarray
    seed: int = 0

    @property
    def num_frames(self) -> int:
        return int(self.transl.shape[0])


@dataclass
class TrajectoryLimits:
    """Peaks of a sampled trajectory, from finite differences of its poses.

    Attributes
    ----------
    peak_speed : float
        m/s, central differences of the pivot position.
    peak_acceleration : float
        m/s^2, second differences.
    peak_angular_speed : float
        rad/s, from the relative rotation across two frames.
    peak_angular_acceleration : float
        rad/s^2.
    start_speed : float
        m/s, forward difference over the first two frames.
    violations : list of str
        Limits of the config that are broken (empty if none or no config given).
    """

    peak_speed: float
    peak_acceleration: float
    peak_angular_speed: float
    peak_angular_acceleration: float
    start_speed: float
    violations: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.violations


def min_frames(config: TrajectoryConfig | None = None) -> int:
    """The fewest frames a trajectory of ``config`` can have: the initial rest and one
    segment of the shortest duration (and never fewer than 3)."""
    cfg = config or TrajectoryConfig()
    # The small slack keeps 0.8 s at 30 fps from rounding up to a 26th frame.
    return max(3, int(np.ceil((cfg.initial_rest + cfg.min_segment_duration) * cfg.fps - 1e-9)) + 1)


def min_jerk_profile(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk progress and its derivatives with respect to ``tau``.

    Parameters
    ----------
    tau : (n,) float
        Normalised time, clipped to [0, 1].

    Returns
    -------
    s, ds, dds : (n,) float
        ``s(tau)``, ``s'(tau)``, ``s''(tau)``.
    """
    tau = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    t2, t3 = tau * tau, tau * tau * tau
    s = 10 * t3 - 15 * t3 * tau + 6 * t3 * t2
    ds = 30 * t2 - 60 * t3 + 30 * t3 * tau
    dds = 60 * tau - 180 * t2 + 120 * t3
    return s, ds, dds


def _segment_duration(length: float, angle: float, target_speed: float, cfg: TrajectoryConfig) -> float:
    """Shortest duration meeting every limit for a segment of ``length`` m and ``angle`` rad."""
    return max(
        cfg.min_segment_duration,
        PEAK_SPEED_FACTOR * length / target_speed,
        np.sqrt(PEAK_ACCEL_FACTOR * length / cfg.max_acceleration),
        PEAK_SPEED_FACTOR * angle / cfg.max_angular_speed,
        np.sqrt(PEAK_ACCEL_FACTOR * angle / cfg.max_angular_acceleration),
    )


def _draw_waypoint(rng: np.random.Generator, previous: np.ndarray, cfg: TrajectoryConfig) -> np.ndarray:
    center = np.asarray(cfg.workspace_center, dtype=np.float64)
    for _ in range(1000):
        candidate = center + rng.uniform(-0.5, 0.5, size=3) * cfg.workspace_size
        if np.linalg.norm(candidate - previous) >= cfg.min_step:
            return candidate
    raise HprError(
        f"trajectory: no waypoint at least {cfg.min_step} m from the last one in a "
        f"{cfg.workspace_size} m workspace; lower min_step"
    )


def _draw_orientation(rng: np.random.Generator, start: Rotation, previous: Rotation, cfg: TrajectoryConfig) -> Rotation:
    max_tilt = np.deg2rad(cfg.max_tilt_deg)
    min_rot = np.deg2rad(cfg.min_rotation_deg)
    if min_rot > 2 * max_tilt:
        raise HprError("trajectory: min_rotation_deg exceeds twice max_tilt_deg; no orientation fits")
    for _ in range(1000):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        # World-frame tilt about the start: the start orientation is the grasp's "upright".
        candidate = Rotation.from_rotvec(axis * rng.uniform(0.0, max_tilt)) * start
        if (previous.inv() * candidate).magnitude() >= min_rot:
            return candidate
    raise HprError("trajectory: cannot draw an orientation waypoint; widen max_tilt_deg")


def _plan(rng, num_frames, start_rotation, start_position, cfg):
    """Waypoints and timing: lists of (t0, t1, p_a, p_b, R_a, phi)."""
    duration = (num_frames - 1) / cfg.fps
    segments = []
    t = cfg.initial_rest
    p_prev, r_prev = start_position, start_rotation
    while t < duration:
        p_next = _draw_waypoint(rng, p_prev, cfg)
        r_next = _draw_orientation(rng, start_rotation, r_prev, cfg)
        phi = (r_prev.inv() * r_next).as_rotvec()
        target = rng.uniform(*cfg.peak_speed_range)
        seg_d = _segment_duration(float(np.linalg.norm(p_next - p_prev)), float(np.linalg.norm(phi)), target, cfg)
        segments.append((t, t + seg_d, p_prev, p_next, r_prev, phi))
        t += seg_d + rng.uniform(*cfg.pause_range)
        p_prev, r_prev = p_next, r_next
    return segments


def _sample(segments, times, start_rotation, start_position):
    n = times.shape[0]
    position = np.tile(start_position, (n, 1))
    velocity = np.zeros((n, 3))
    acceleration = np.zeros((n, 3))
    omega = np.zeros((n, 3))
    alpha = np.zeros((n, 3))
    rot_rel = np.zeros((n, 3))  # rotvec of R_a^T R(t) within the active segment
    anchor = [start_rotation] * n
    for t0, t1, p_a, p_b, r_a, phi in segments:
        d = t1 - t0
        # Frames from this segment's start on belong to it (or rest at its end).
        sel = times >= t0
        if not np.any(sel):
            continue
        s, ds, dds = min_jerk_profile((times[sel] - t0) / d)
        position[sel] = p_a + s[:, None] * (p_b - p_a)
        velocity[sel] = ds[:, None] * (p_b - p_a) / d
        acceleration[sel] = dds[:, None] * (p_b - p_a) / d**2
        w_axis = r_a.apply(phi)
        omega[sel] = ds[:, None] * w_axis / d
        alpha[sel] = dds[:, None] * w_axis / d**2
        rot_rel[sel] = s[:, None] * phi
        for i in np.flatnonzero(sel):
            anchor[i] = r_a
    rotations = Rotation.concatenate([anchor[i] * Rotation.from_rotvec(rot_rel[i]) for i in range(n)])
    return position, velocity, acceleration, omega, alpha, rotations


def make_trajectory(
    num_frames: int,
    seed: int = 0,
    config: TrajectoryConfig | None = None,
    *,
    pivot: np.ndarray | None = None,
    start_rotvec: np.ndarray | None = None,
    start_position: np.ndarray | None = None,
) -> Trajectory:
    """Draw a smooth, human-like object trajectory (see the module docstring).

    Parameters
    ----------
    num_frames : int
        T, the number of frames.
    seed : int
        Seed of the random stream; the same seed gives the same trajectory.
    config : TrajectoryConfig, optional
        Limits and ranges; defaults as documented there.
    pivot : (3,) float, optional
        Object-frame point whose speed and acceleration are limited and reported
        (pass the centre of mass); default the object origin.
    start_rotvec : (3,) float, optional
        Initial object-to-world rotation; default identity.
    start_position : (3,) float, optional
        Initial world position of the pivot; default the workspace centre.

    Returns
    -------
    Trajectory
    """
    cfg = config or TrajectoryConfig()
    pivot = np.zeros(3) if pivot is None else np.asarray(pivot, dtype=np.float64).reshape(3)
    start_r = Rotation.from_rotvec(np.zeros(3) if start_rotvec is None else np.asarray(start_rotvec, dtype=np.float64))
    start_p = np.asarray(cfg.workspace_center if start_position is None else start_position, dtype=np.float64)
    require_finite("trajectory pivot", pivot)
    require_finite("trajectory start pose", np.concatenate([start_r.as_rotvec(), start_p]))
    if num_frames < min_frames(cfg):
        raise HprError(
            f"trajectory: {num_frames} frames at {cfg.fps} fps is too short; "
            f"at least {min_frames(cfg)} frames are needed"
        )
    rng = np.random.default_rng(seed)
    times = np.arange(num_frames) / cfg.fps
    for _ in range(cfg.max_attempts):
        segments = _plan(rng, num_frames, start_r, start_p, cfg)
        position, velocity, acceleration, omega, alpha, rotations = _sample(segments, times, start_r, start_p)
        transl = position - rotations.apply(pivot)
        limits = check_trajectory_limits(rotations.as_rotvec(), transl, cfg.fps, pivot=pivot, config=cfg)
        if limits.ok:
            return Trajectory(
                rotvec=rotations.as_rotvec(),
                transl=transl,
                position=position,
                velocity=velocity,
                acceleration=acceleration,
                angular_velocity=omega,
                angular_acceleration=alpha,
                pivot=pivot,
                fps=cfg.fps,
                segment_times=np.array([(s[0], s[1]) for s in segments]),
                seed=seed,
            )
    raise HprError(
        f"trajectory: no draw within the limits after {cfg.max_attempts} attempts "
        f"({num_frames} frames); use more frames or wider ranges"
    )


def check_trajectory_limits(
    rotvec: np.ndarray,
    transl: np.ndarray,
    fps: float,
    *,
    pivot: np.ndarray | None = None,
    config: TrajectoryConfig | None = None,
) -> TrajectoryLimits:
    """Peak speed, acceleration and angular speed of sampled poses.

    Uses finite differences only, so it checks any trajectory, not just generated
    ones. Central differences average the true derivative over two frames, so they
    never exceed its peak: the upper bounds are checked without tolerance. Angular
    peaks come from relative rotations across two frames and are checked with 5 %
    tolerance for that approximation.

    Parameters
    ----------
    rotvec, transl : (T, 3) float
        Object-to-world poses.
    fps : float
    pivot : (3,) float, optional
        Object-frame point whose motion is measured (default the origin).
    config : TrajectoryConfig, optional
        If given, ``violations`` lists the limits the trajectory breaks.

    Returns
    -------
    TrajectoryLimits
    """
    rotvec = np.asarray(rotvec, dtype=np.float64)
    transl = np.asarray(transl, dtype=np.float64)
    if rotvec.ndim != 2 or rotvec.shape[1] != 3 or rotvec.shape != transl.shape or rotvec.shape[0] < 3:
        raise HprError(f"trajectory: rotvec {rotvec.shape} and transl {transl.shape} must both be (T >= 3, 3)")
    require_finite("trajectory poses", np.concatenate([rotvec, transl]))
    dt = 1.0 / fps
    rot = Rotation.from_rotvec(rotvec)
    pivot = np.zeros(3) if pivot is None else np.asarray(pivot, dtype=np.float64)
    p = rot.apply(pivot) + transl
    vel = (p[2:] - p[:-2]) / (2 * dt)
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2
    # World angular velocity: R_{i+1} R_{i-1}^T = exp(2 dt [omega]x).
    omega = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * dt)
    step = (rot[1:] * rot[:-1].inv()).as_rotvec() / dt  # at half frames
    alpha = (step[1:] - step[:-1]) / dt
    limits = TrajectoryLimits(
        peak_speed=float(np.linalg.norm(vel, axis=1).max()),
        peak_acceleration=float(np.linalg.norm(acc, axis=1).max()),
        peak_angular_speed=float(np.linalg.norm(omega, axis=1).max()),
        peak_angular_acceleration=float(np.linalg.norm(alpha, axis=1).max()),
        start_speed=float(np.linalg.norm(p[1] - p[0]) / dt),
    )
    if config is not None:
        lo, hi = config.peak_speed_range
        v = limits
        if not lo <= v.peak_speed <= hi:
            v.violations.append(f"peak speed {v.peak_speed:.3f} m/s outside [{lo}, {hi}]")
        if v.peak_acceleration > config.max_acceleration:
            v.violations.append(f"peak acceleration {v.peak_acceleration:.3f} m/s^2 above {config.max_acceleration}")
        if v.peak_angular_speed > 1.05 * config.max_angular_speed:
            v.violations.append(f"peak angular speed {v.peak_angular_speed:.3f} rad/s above {config.max_angular_speed}")
        if v.peak_angular_acceleration > 1.05 * config.max_angular_acceleration:
            v.violations.append(
                f"peak angular acceleration {v.peak_angular_acceleration:.3f} rad/s^2 "
                f"above {config.max_angular_acceleration}"
            )
    return limits
