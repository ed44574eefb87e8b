"""Noise protocols: the noisy pose estimates hpr refines, drawn at load time.

- ``none``: the sequence as stored.
- ``paper``: each finger pose coefficient multiplied by its own draw of
  N(1, 0.1), the paper's protocol ("we multiplied the MANO finger pose parameters
  with noise from N(1, 0.1)", Sec. 4). A shared (P,) pose gets P draws; a per-frame
  (T, P) pose gets T x P independent draws.
- ``jitter`` (hpr's, harder): ``paper``, plus independent per-frame rigid noise on
  the hand and on the object: translation N(0, 5 mm) per axis and a rotation whose
  axis-angle vector is N(0, 3 deg) per axis, applied in the world frame. The hand
  turns about its wrist joint and the object about its centre of mass, so rotation
  noise does not also shift them.
- ``calibrated``: ``paper`` with the multiplicative sigma that gives the benchmark the
  paper's initial MPJPE (8.95 mm on ContactPose); :data:`CALIBRATED_POSE_SIGMA`,
  fitted by ``benchmarks/calibrate_noise.py``.
- ``estimator``: errors like a single-image hand-object estimator's, correlated in
  time (see :func:`correlated_noise`): the hand's global rotation about its wrist, a
  per-frame additive finger pose error, and the object's translation and rotation
  (about its centre of mass). The wrist itself is left in place because the published
  figures it imitates are measured relative to the true wrist (HOISDF, Qi et al.
  CVPR 2024, on DexYCB: hand joint error 10.1 mm, 5.13 mm after Procrustes
  alignment, object centre error 27.6 mm, corner error 35.8 mm; as tabulated in
  VPHO, AAAI 2026). The four magnitudes of :class:`NoiseParams` were fitted to those
  four figures on the benchmark by ``benchmarks/calibrate_noise.py``
  (``reports/benchmark.md``).

Ground truth (``gt_joints``, ``gt_contact``, ``gt_hand_force``) is never touched, and
every protocol but ``none`` records the clean object pose as ``gt_object_rotvec`` /
``gt_object_transl`` (unless the sequence has them), so object pose errors can be
scored; a shared finger pose becomes per frame under ``estimator`` only.
Draws come from ``numpy.random.default_rng([seed, crc32(sequence name)])``: the same
seed and sequence give the same noise, and different sequences of a data set get
independent noise. The ``paper`` draws come first, so ``jitter`` with a seed has the
same finger noise as ``paper`` with that seed. The protocol, seed and sigmas are
recorded in ``sequence.meta["noise"]``.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from hpr.data.sequence import Sequence
from hpr.errors import HprError

NOISE_PROTOCOLS = ("none", "paper", "jitter", "calibrated", "estimator")

#: The multiplicative finger-pose sigma of ``calibrated``: the mean initial MPJPE of
#: the benchmark (v2, generator hpr-bench/3, seed 0, made 18 Dec 2026) is then the
#: paper's 8.95 mm (benchmarks/calibrate_noise.py: 0.5882; 0.505 on benchmark v1).
#: Re-fit it whenever the grasps change.
CALIBRATED_POSE_SIGMA = 0.588


@dataclass
class NoiseParams:
    """Magnitudes of the noise protocols.

    Attributes
    ----------
    pose_sigma : float
        Standard deviation of the multiplicative finger-pose noise (mean 1). Paper: 0.1.
        ``calibrated`` uses :data:`CALIBRATED_POSE_SIGMA` instead.
    translation_sigma : float
        ``jitter``: per-axis translation noise, metres.
    rotation_sigma_deg : float
        ``jitter``: per-axis standard deviation of the rotation-vector noise, degrees.
    estimator_hand_rotation_deg : float
        ``estimator``: per-axis sigma of the hand's global rotation error, degrees.
    estimator_finger_sigma : float
        ``estimator``: per-coefficient sigma of the additive finger pose error, in the
        sequence's pose space (radians for axis-angle; PCA coefficients otherwise).
    estimator_object_translation : float
        ``estimator``: per-axis sigma of the object's translation error, metres.
    estimator_object_rotation_deg : float
        ``estimator``: per-axis sigma of the object's rotation error, degrees.
    estimator_correlation_time : float
        ``estimator``: time scale of the smooth part of every error, seconds (an
        assumption: published figures give none; errors of single-image estimators
        persist over occluded stretches of a fraction of a second to a second).
    estimator_white_share : float
        ``estimator``: share of each error's variance that is independent per frame
        (the rest is the smooth drift); an assumption, as above.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"estimator_white_share": "[0, 1]"}

    pose_sigma: float = 0.1
    translation_sigma: float = 0.005
    rotation_sigma_deg: float = 3.0
    # Fitted on benchmark v2 (seed 0, 18 Dec 2026) by benchmarks/calibrate_noise.py.
    estimator_hand_rotation_deg: float = 3.65
    estimator_finger_sigma: float = 0.107
    estimator_object_translation: float = 0.0187
    estimator_object_rotation_deg: float = 8.49
    estimator_correlation_time: float = 0.5
    estimator_white_share: float = 0.35


def correlated_noise(
    rng: np.random.Generator, num_frames: int, dim: int, *, fps: float, correlation_time: float, white_share: float
) -> np.ndarray:
    """(T, dim) zero-mean noise of unit variance per component, correlated in time.

    The sum of a smooth drift (white noise filtered by a Gaussian of standard deviation
    ``correlation_time``, rescaled to unit variance) and independent per-frame noise,
    with variances ``1 - white_share`` and ``white_share``.

    Parameters
    ----------
    rng : numpy.random.Generator
    num_frames, dim : int
    fps : float
        Frames per second of the sequence.
    correlation_time : float
        Seconds; 0 gives white noise only.
    white_share : float
        In [0, 1].
    """
    from scipy.ndimage import gaussian_filter1d

    if not 0.0 <= white_share <= 1.0:
        raise HprError(f"estimator_white_share must be in [0, 1], not {white_share}")
    if correlation_time < 0:
        raise HprError(f"estimator_correlation_time must be >= 0 s, not {correlation_time}")
    white = rng.normal(0.0, 1.0, (num_frames, dim))
    drift = rng.normal(0.0, 1.0, (num_frames, dim))  # with no time scale the drift is white too
    width = correlation_time * fps  # frames
    if width > 0:
        # Filter a longer stretch so that the ends are as smooth and as large as the middle.
        pad = int(np.ceil(4 * width))
        long = rng.normal(0.0, 1.0, (num_frames + 2 * pad, dim))
        drift = gaussian_filter1d(long, width, axis=0, mode="constant", truncate=4.0)[pad : pad + num_frames]
        impulse = np.zeros(2 * pad + 1)
        impulse[pad] = 1.0
        drift /= np.sqrt(np.sum(gaussian_filter1d(impulse, width, mode="constant", truncate=4.0) ** 2))
    return np.sqrt(white_share) * white + np.sqrt(1.0 - white_share) * drift


def noise_rng(seed: int, name: str) -> np.random.Generator:
    """The random stream of one sequence: ``default_rng([seed, crc32(name)])``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise HprError(f"noise seed must be a non-negative integer, not {seed!r}")
    return np.random.default_rng([int(seed), zlib.crc32(name.encode("utf-8"))])


def perturb_hand_poses(
    global_orient: np.ndarray, transl: np.ndarray, rot_noise: np.ndarray, transl_noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Apply a world-frame rigid perturbation about the wrist to hand-layer poses.

    The perturbation of frame ``t`` maps a world point ``x`` to
    ``R_n (x - w) + w + n`` with ``w`` the wrist joint's world position. Because the
    hand layer rotates about the wrist and adds its translation last
    (``x = R (v - J0) + J0 + transl``, ``w = J0 + transl``), the result is again a
    layer pose: ``R' = R_n R`` and ``transl' = transl + n``, whatever the betas.

    Parameters
    ----------
    global_orient, transl : (T, 3) float
        Hand-layer global rotation (axis-angle) and translation, world frame.
    rot_noise : (T, 3) float
        Axis-angle of ``R_n`` per frame, radians.
    transl_noise : (T, 3) float
        ``n`` per frame, metres.

    Returns
    -------
    global_orient, transl : (T, 3) float
    """
    r = Rotation.from_rotvec(rot_noise) * Rotation.from_rotvec(global_orient)
    return r.as_rotvec(), np.asarray(transl, dtype=np.float64) + transl_noise


def perturb_object_poses(
    rotvec: np.ndarray,
    transl: np.ndarray,
    center_of_mass: np.ndarray,
    rot_noise: np.ndarray,
    transl_noise: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply a world-frame rigid perturbation about the centre of mass to object poses.

    Frame ``t`` maps a world point ``x`` to ``R_n (x - c) + c + n`` with
    ``c = R c_o + t`` the centre of mass in the world.

    Parameters
    ----------
    rotvec, transl : (T, 3) float
        Object-to-world poses.
    center_of_mass : (3,) float
        Object frame, metres.
    rot_noise, transl_noise : (T, 3) float
        Axis-angle of ``R_n`` (radians) and ``n`` (metres) per frame.

    Returns
    -------
    rotvec, transl : (T, 3) float
    """
    r = Rotation.from_rotvec(rotvec)
    com_world = r.apply(center_of_mass) + transl
    r_new = Rotation.from_rotvec(rot_noise) * r
    return r_new.as_rotvec(), com_world + transl_noise - r_new.apply(center_of_mass)


def apply_noise(
    sequence: Sequence, protocol: str = "none", seed: int = 0, params: NoiseParams | None = None
) -> Sequence:
    """A noisy copy of ``sequence`` under ``protocol`` (see the module docstring).

    Parameters
    ----------
    sequence : Sequence
    protocol : {"none", "paper", "jitter", "calibrated", "estimator"}
    seed : int
        Non-negative; with the sequence's name it fixes the draws.
    params : NoiseParams, optional
        Magnitudes; defaults are the protocols' documented values.

    Returns
    -------
    Sequence
        A new sequence (the input is not modified); ``meta["noise"]`` records the
        protocol, seed and magnitudes.
    """
    if protocol not in NOISE_PROTOCOLS:
        raise HprError(f"noise protocol must be one of {', '.join(NOISE_PROTOCOLS)}, not {protocol!r}")
    params = params or NoiseParams()
    rng = noise_rng(seed, sequence.name)
    previous = sequence.meta.get("noise", {})
    already = isinstance(previous, dict) and previous.get("protocol", "none") != "none"
    if protocol == "none" and already:
        return sequence  # keep the record of the noise it already has
    if protocol != "none" and already:
        raise HprError(
            f"sequence '{sequence.name}' already carries '{previous['protocol']}' noise "
            f"(seed {previous.get('seed')}); load the clean sequence to add noise"
        )
    meta = dict(sequence.meta)
    meta["noise"] = {"protocol": protocol, "seed": int(seed), **asdict(params)}
    if protocol == "none":
        return sequence.replace(meta=meta)
    # The clean object pose becomes the truth the refined one is scored against (a
    # sequence that already names its true pose keeps it).
    if sequence.gt_object_rotvec is None:
        truth = {"gt_object_rotvec": sequence.object_rotvec.copy(), "gt_object_transl": sequence.object_transl.copy()}
    else:
        truth = {}
    if protocol == "estimator":
        return sequence.replace(meta=meta, **truth, **_estimator_changes(sequence, params, rng))
    if protocol == "calibrated":
        meta["noise"]["pose_sigma"] = CALIBRATED_POSE_SIGMA
    sigma = meta["noise"]["pose_sigma"]
    changes: dict = {
        "hand_pose": sequence.hand_pose * rng.normal(1.0, sigma, size=sequence.hand_pose.shape),
        **truth,
    }
    if protocol == "jitter":
        t = sequence.num_frames
        sigma_r = np.deg2rad(params.rotation_sigma_deg)
        sigma_t = params.translation_sigma
        hand_r, hand_t = rng.normal(0, sigma_r, (t, 3)), rng.normal(0, sigma_t, (t, 3))
        obj_r, obj_t = rng.normal(0, sigma_r, (t, 3)), rng.normal(0, sigma_t, (t, 3))
        changes["hand_global_orient"], changes["hand_transl"] = perturb_hand_poses(
            sequence.hand_global_orient, sequence.hand_transl, hand_r, hand_t
        )
        changes["object_rotvec"], changes["object_transl"] = perturb_object_poses(
            sequence.object_rotvec, sequence.object_transl, sequence.object.center_of_mass, obj_r, obj_t
        )
    return sequence.replace(meta=meta, **changes)


def _estimator_changes(sequence: Sequence, params: NoiseParams, rng: np.random.Generator) -> dict:
    """The ``estimator`` protocol's new poses (see the module docstring)."""
    t, fps = sequence.num_frames, float(sequence.fps)
    kw = dict(fps=fps, correlation_time=params.estimator_correlation_time, white_share=params.estimator_white_share)
    hand_rot = np.deg2rad(params.estimator_hand_rotation_deg) * correlated_noise(rng, t, 3, **kw)
    fingers = params.estimator_finger_sigma * correlated_noise(rng, t, sequence.pose_dim, **kw)
    obj_t = params.estimator_object_translation * correlated_noise(rng, t, 3, **kw)
    obj_r = np.deg2rad(params.estimator_object_rotation_deg) * correlated_noise(rng, t, 3, **kw)
    changes = {"hand_pose": sequence.finger_pose_per_frame() + fingers}
    changes["hand_global_orient"], changes["hand_transl"] = perturb_hand_poses(
        sequence.hand_global_orient, sequence.hand_transl, hand_rot, np.zeros((t, 3))
    )
    changes["object_rotvec"], changes["object_transl"] = perturb_object_poses(
        sequence.object_rotvec, sequence.object_transl, sequence.object.center_of_mass, obj_r, obj_t
    )
    return changes
