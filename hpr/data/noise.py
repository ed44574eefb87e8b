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

Ground truth (``gt_joints``, ``gt_contact``, ``gt_hand_force``) is never touched.
Draws come from ``numpy.random.default_rng([seed, crc32(sequence name)])``: the same
seed and sequence give the same noise, and different sequences of a data set get
independent noise. The ``paper`` draws come first, so ``jitter`` with a seed has the
same finger noise as ``paper`` with that seed. The protocol, seed and sigmas are
recorded in ``sequence.meta["noise"]``.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hpr.data.sequence import Sequence
from hpr.errors import HprError

NOISE_PROTOCOLS = ("none", "paper", "jitter")


@dataclass
class NoiseParams:
    """Magnitudes of the noise protocols.

    Attributes
    ----------
    pose_sigma : float
        Standard deviation of the multiplicative finger-pose noise (mean 1). Paper: 0.1.
    translation_sigma : float
        ``jitter``: per-axis translation noise, metres.
    rotation_sigma_deg : float
        ``jitter``: per-axis standard deviation of the rotation-vector noise, degrees.
    """

    pose_sigma: float = 0.1
    translation_sigma: float = 0.005
    rotation_sigma_deg: float = 3.0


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
    protocol : {"none", "paper", "jitter"}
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
    changes: dict = {}
    changes["hand_pose"] = sequence.hand_pose * rng.normal(1.0, params.pose_sigma, size=sequence.hand_pose.shape)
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
