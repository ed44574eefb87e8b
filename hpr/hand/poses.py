"""Joint frames, joint limits, named hand poses, and the pose corpus behind the PCA.

Finger pose in MANO's format is 15 axis-angle vectors (45 values), one per finger
joint, each a rotation relative to the parent joint, expressed in the rest frame
(MANO's rest frames are aligned with the model's axes). hpr also describes a finger
joint by three angles about its own axes (rows of ``joint_axes[j]``):

- **flexion** (first row): positive curls the digit towards the palm;
- **abduction** (second row): sideways, in the palm plane for the fingers (positive
  towards the thumb side); for the thumb's CMC joint, palmar abduction (positive
  lifts the thumb out of the palm plane, palmwards);
- **twist** (third row, along the bone).

The rotation is ``R = exp(f a_flex) @ exp(b a_abd) @ exp(t a_twist)``, which is what
three MuJoCo hinge joints with these axes, in this order on one body, produce.
Axes are rotation axes: mirroring a model to the other side maps each axis ``a`` to
``-M a`` (M the reflection), so the same angles give the mirrored pose.

``JOINT_LIMITS_DEG`` holds approximate clinical active ranges (finger MCP flexion
-30..90, abduction +-20 trimmed on the side of the middle finger; PIP -5..110; DIP
-10..80; thumb CMC flexion -20..50, palmar abduction 0..60 (with 10 degrees of slack
below 0 so the flat template is inside);
thumb MCP 0..60; thumb IP -10..80); the off-axis degrees of freedom of hinge joints get
a few degrees, enough to absorb fitting noise.

The corpus (:func:`build_pose_corpus`) is documented in :class:`PoseCorpusConfig`;
its PCA gives ``hands_components`` and ``hands_mean`` of the built-in hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hpr.errors import HprError

#: Rows of each digit's joints, base to tip, in the (15, ...) finger-joint arrays (row r
#: is MANO joint r + 1). Not MANO's native joint numbers, which count the wrist as 0.
DIGIT_POSE_ROWS = {
    "index": (0, 1, 2),
    "middle": (3, 4, 5),
    "pinky": (6, 7, 8),
    "ring": (9, 10, 11),
    "thumb": (12, 13, 14),
}
#: The four long fingers: every digit but the thumb.
LONG_FINGERS = ("index", "middle", "ring", "pinky")

# (flexion, abduction, twist) ranges in degrees, per joint of a chain.
_FINGER_LIMITS = (
    ((-30.0, 90.0), (-20.0, 20.0), (-10.0, 10.0)),  # MCP (abduction: _MCP_ABDUCTION)
    ((-5.0, 110.0), (-5.0, 5.0), (-5.0, 5.0)),  # PIP
    ((-10.0, 80.0), (-5.0, 5.0), (-5.0, 5.0)),  # DIP
)
_THUMB_LIMITS = (
    ((-20.0, 50.0), (-10.0, 60.0), (-20.0, 45.0)),  # CMC
    ((-10.0, 60.0), (-10.0, 10.0), (-10.0, 10.0)),  # MCP
    ((-10.0, 80.0), (-5.0, 5.0), (-5.0, 5.0)),  # IP
)


#: MCP abduction range of each finger, degrees (positive towards the thumb side). The
#: template's fingers splay (index -6, middle -1, ring +5, little +11 degrees from the
#: hand axis), so the range towards the middle finger is cut to about where a straight
#: finger meets its straight neighbour; the limits do not stop fingers from touching.
_MCP_ABDUCTION = {"index": (-10.0, 20.0), "middle": (-15.0, 15.0), "ring": (-15.0, 10.0), "pinky": (-20.0, 10.0)}


def _limits_table() -> np.ndarray:
    out = np.zeros((15, 3, 2))
    for name, rows in DIGIT_POSE_ROWS.items():
        table = _THUMB_LIMITS if name == "thumb" else _FINGER_LIMITS
        out[list(rows)] = np.asarray(table)
        if name != "thumb":
            out[rows[0], 1] = _MCP_ABDUCTION[name]
    return out


#: (15, 3, 2) float: lower/upper angle about (flexion, abduction, twist), degrees.
JOINT_LIMITS_DEG = _limits_table()


def joint_limits() -> np.ndarray:
    """(15, 3, 2) float: :data:`JOINT_LIMITS_DEG` in radians."""
    return np.radians(JOINT_LIMITS_DEG)


# --------------------------------------------------------------------------- frames


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _perp(v: np.ndarray, d: np.ndarray) -> np.ndarray:
    return _unit(v - (v @ d) * d)


#: Tilt of the thumb's CMC flexion direction out of the palm plane: tan of the angle
#: between the ulnar (across the palm) direction and the flexion direction.
THUMB_CMC_FLEXION_PALMAR = 1.3


def estimate_joint_axes(joints: np.ndarray, side: str = "right", tips: np.ndarray | None = None) -> np.ndarray:
    """Flexion, abduction and twist axes of the 15 finger joints from a rest skeleton.

    Parameters
    ----------
    joints : (16, 3) float
        Rest joints in MANO's order.
    side : {"right", "left"}
    tips : (5, 3) float, optional
        Fingertips (thumb, index, middle, ring, pinky) giving the direction of the last
        segments; without them the last segment continues the one before.

    Returns
    -------
    (15, 3, 3) float
        Rows of ``[j]``: unit flexion, abduction and twist axes of joint ``j + 1``.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if side == "left":
        mirror = np.array([-1.0, 1.0, 1.0])
        right_tips = None if tips is None else np.asarray(tips) * mirror
        axes = estimate_joint_axes(joints * mirror, "right", right_tips)
        return -axes * mirror  # axes are pseudo-vectors: a -> -M a
    if side != "right":
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    tip_of = dict(zip(("thumb", "index", "middle", "ring", "pinky"), tips)) if tips is not None else {}
    # For a right hand, cross(index1 - wrist, pinky1 - wrist) points out of the palm.
    palmar = _unit(np.cross(joints[1] - joints[0], joints[7] - joints[0]))
    axes = np.zeros((15, 3, 3))
    for name, rows in DIGIT_POSE_ROWS.items():
        chain = [r + 1 for r in rows]
        pts = [joints[j] for j in chain]
        pts.append(tip_of[name] if name in tip_of else 2 * pts[2] - pts[1])
        for k, row in enumerate(rows):
            d = _unit(pts[k + 1] - pts[k])
            n = _perp(palmar, d)
            if name != "thumb":
                flex_dir, abd_axis = n, None
            elif k == 0:
                # CMC: flexion sweeps the thumb across the palm towards the fingers, in
                # front of the palm (the flat template's thumb lies in the palm plane,
                # where a pure in-plane sweep would cut the index); abduction lifts it
                # palmwards, perpendicular to that.
                towards = joints[4] - pts[k]
                ulnar = _unit(towards - (towards @ d) * d - (towards @ n) * n)
                flex_dir = _unit(ulnar + THUMB_CMC_FLEXION_PALMAR * n)
                abd_axis = np.cross(d, _unit(n - (n @ flex_dir) * flex_dir))
            else:
                # The thumb pad faces halfway between palmar and the fingers.
                towards = _perp(joints[4] - pts[k], d)
                flex_dir, abd_axis = _perp(n + towards, d), None
            flex_axis = _unit(np.cross(d, flex_dir))
            if abd_axis is None:
                abd_axis = np.cross(d, flex_axis)
            axes[row] = np.vstack([flex_axis, _unit(abd_axis), d])
    return axes


def angles_to_axis_angle(angles: np.ndarray, joint_axes: np.ndarray) -> np.ndarray:
    """Joint angles -> MANO finger pose.

    Parameters
    ----------
    angles : (..., 15, 3) float
        Flexion, abduction, twist of each finger joint, radians.
    joint_axes : (15, 3, 3) float

    Returns
    -------
    (..., 45) float
        Axis-angle finger pose.
    """
    from scipy.spatial.transform import Rotation

    angles = np.asarray(angles, dtype=np.float64)
    lead = angles.shape[:-2]
    local = Rotation.from_euler("XYZ", angles.reshape(-1, 3)).as_matrix().reshape(-1, 15, 3, 3)
    world = np.einsum("jab,njbc,jcd->njad", np.transpose(joint_axes, (0, 2, 1)), local, joint_axes)
    rotvec = Rotation.from_matrix(world.reshape(-1, 3, 3)).as_rotvec()
    return rotvec.reshape(lead + (45,))


def axis_angle_to_angles(pose: np.ndarray, joint_axes: np.ndarray) -> np.ndarray:
    """MANO finger pose (..., 45) -> joint angles (..., 15, 3) (inverse of the above)."""
    from scipy.spatial.transform import Rotation

    pose = np.asarray(pose, dtype=np.float64)
    lead = pose.shape[:-1]
    world = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(-1, 15, 3, 3)
    local = np.einsum("jab,njbc,jdc->njad", joint_axes, world, joint_axes)
    return Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("XYZ").reshape(lead + (15, 3))


# --------------------------------------------------------------------------- named poses


def _pose_deg(fingers: dict, thumb: tuple, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Build (15, 3) degrees from per-finger (mcp_flex, mcp_abd, pip_flex[, dip_flex])."""
    out = np.zeros((15, 3))
    for name in LONG_FINGERS:
        spec = fingers.get(name, default)
        mcp_f, mcp_a, pip = spec[:3]
        dip = spec[3] if len(spec) > 3 else 2.0 / 3.0 * pip
        r = DIGIT_POSE_ROWS[name]
        out[r[0], :2] = (mcp_f, mcp_a)
        out[r[1], 0] = pip
        out[r[2], 0] = dip
    cmc_f, cmc_a, cmc_t, mcp, ip = thumb
    r = DIGIT_POSE_ROWS["thumb"]
    out[r[0]] = (cmc_f, cmc_a, cmc_t)
    out[r[1], 0] = mcp
    out[r[2], 0] = ip
    return out


def _all(spec: tuple) -> dict:
    return {name: spec for name in LONG_FINGERS}


#: Named poses as joint angles in degrees, (15, 3) each. DIP flexion is 2/3 of PIP
#: flexion unless given. They follow a grasp taxonomy (Feix et al.'s GRASP taxonomy
#: names): flat hand, relaxed, fist, cylindrical power grasp (about 40 mm), spherical,
#: tripod, tip pinch (thumb-index), middle pinch (thumb-middle), lateral (key) pinch,
#: pointing and hook.
NAMED_POSES_DEG = {
    "flat": np.zeros((15, 3)),
    "relaxed": _pose_deg(_all((15.0, 0.0, 20.0)), (5.0, 15.0, 5.0, 10.0, 10.0)),
    "fist": _pose_deg(_all((85.0, 0.0, 95.0)), (-10.0, 5.0, -10.0, 25.0, 70.0)),
    "power": _pose_deg(
        {"index": (55.0, 0.0, 65.0), "middle": (58.0, 0.0, 68.0), "ring": (60.0, 0.0, 68.0),
         "pinky": (62.0, 0.0, 68.0)},
        (20.0, 50.0, 25.0, 20.0, 20.0),
    ),
    "spherical": _pose_deg(
        {"index": (30.0, 8.0, 35.0), "middle": (32.0, 0.0, 35.0), "ring": (34.0, -6.0, 35.0),
         "pinky": (36.0, -12.0, 35.0)},
        (10.0, 50.0, 25.0, 15.0, 15.0),
    ),
    "tripod": _pose_deg(
        {"index": (46.0, 0.0, 38.0, 38.0), "middle": (43.0, 0.0, 39.0, 57.0), "ring": (60.0, 0.0, 70.0),
         "pinky": (65.0, 0.0, 70.0)},
        (20.0, -1.0, 12.0, 38.0, -10.0),
    ),
    "pinch": _pose_deg(
        {"index": (28.0, 0.0, 48.0, 59.0), "middle": (35.0, 0.0, 40.0), "ring": (35.0, 0.0, 40.0),
         "pinky": (35.0, 0.0, 40.0)},
        (2.0, -6.0, 13.0, 50.0, -9.0),
    ),
    "pinch_middle": _pose_deg(
        {"index": (20.0, 0.0, 20.0), "middle": (40.0, 0.0, 55.0, 42.0), "ring": (35.0, 0.0, 40.0),
         "pinky": (35.0, 0.0, 40.0)},
        (25.0, 2.0, 2.0, 15.0, 47.0),
    ),
    "lateral": _pose_deg(
        {"index": (60.0, 0.0, 80.0), "middle": (75.0, 0.0, 90.0), "ring": (80.0, 0.0, 90.0),
         "pinky": (80.0, 0.0, 90.0)},
        (-10.0, 0.0, 0.0, 30.0, 45.0),
    ),
    "point": _pose_deg(
        {"index": (0.0, 0.0, 0.0), "middle": (85.0, 0.0, 95.0), "ring": (85.0, 0.0, 95.0),
         "pinky": (85.0, 0.0, 95.0)},
        (-10.0, 5.0, -10.0, 25.0, 70.0),
    ),
    "hook": _pose_deg(_all((0.0, 0.0, 90.0)), (0.0, 10.0, 0.0, 10.0, 10.0)),
}  # fmt: skip

#: Names :func:`named_pose` accepts ("mean" is the model's ``hands_mean``).
POSE_NAMES = tuple(NAMED_POSES_DEG) + ("mean",)


def named_pose_angles(name: str) -> np.ndarray:
    """(15, 3) float: joint angles of a named pose, radians (not "mean")."""
    if name not in NAMED_POSES_DEG:
        raise HprError(f"unknown hand pose {name!r}; choose from {', '.join(POSE_NAMES)}")
    return np.radians(NAMED_POSES_DEG[name])


def model_joint_axes(model) -> np.ndarray:
    """(15, 3, 3) float: the model's ``joint_axes``, or axes estimated from its skeleton."""
    if model.joint_axes is not None:
        return np.asarray(model.joint_axes)
    joints = model.J_regressor @ model.v_template
    tips = model.v_template[model.tip_vertex_ids]
    return estimate_joint_axes(joints, model.side, tips)


def named_pose(name: str, model=None) -> np.ndarray:
    """A named finger pose as MANO's 45 axis-angle values (absolute, not minus the mean).

    Parameters
    ----------
    name : str
        One of :data:`POSE_NAMES`: "flat", "fist", "mean", "power", "pinch", ...
    model : HandModel, optional
        Whose joint axes (and, for "mean", ``hands_mean``) to use; default the
        built-in right hand. A model without ``joint_axes`` (a real MANO file) gets
        axes estimated from its rest skeleton.

    Returns
    -------
    (45,) float
        Use with ``HandLayer(pose_space="axis_angle", flat_hand_mean=True)``.
    """
    if model is None:
        from hpr.hand.loading import load_hand_model

        model = load_hand_model("builtin")
    if name == "mean":
        return np.asarray(model.hands_mean, dtype=np.float64).copy()
    return angles_to_axis_angle(named_pose_angles(name), model_joint_axes(model))


# --------------------------------------------------------------------------- corpus and PCA


@dataclass(frozen=True)
class PoseCorpusConfig:
    """How the pose corpus behind the PCA is drawn.

    Each sample interpolates between two named grasps (both drawn uniformly from
    ``grasps``) with a global weight t ~ U(0, 1) and, per digit, t + N(0,
    ``digit_jitter``) clipped to [0, 1] (digits move partly independently); then adds
    N(0, ``noise_deg``) to every angle (half of it on off-axis degrees of freedom),
    except that each DIP's noise is ``dip_pip_ratio`` x its PIP's noise + N(0,
    ``coupling_noise_deg``) (the grasps themselves have DIP = 2/3 PIP unless a pinch
    needs otherwise, and interpolation keeps that); and clips to the joint limits.
    The named grasps themselves are included once each.

    Attributes
    ----------
    n_samples : int
        Interpolated samples (default 4000).
    grasps : tuple of str
        Named poses the samples interpolate between.
    digit_jitter : float
        Standard deviation of each digit's interpolation weight around the global one.
    noise_deg : float
        Standard deviation of the noise on flexion angles, degrees.
    dip_pip_ratio : float
        DIP flexion over PIP flexion (about 2/3 in natural motion).
    coupling_noise_deg : float
        Noise on the DIP coupling, degrees.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"n_samples": "[1, inf)"}

    n_samples: int = 4000
    grasps: tuple = (
        "flat", "relaxed", "fist", "power", "spherical", "tripod",
        "pinch", "pinch_middle", "lateral", "point", "hook",
    )  # fmt: skip
    digit_jitter: float = 0.2
    noise_deg: float = 3.0
    dip_pip_ratio: float = 2.0 / 3.0
    coupling_noise_deg: float = 3.0


def build_pose_corpus(config: PoseCorpusConfig | None = None, seed: int = 0) -> np.ndarray:
    """Draw the corpus of plausible finger poses (see :class:`PoseCorpusConfig`).

    Returns
    -------
    (n_samples + len(grasps), 15, 3) float
        Joint angles in radians, all within :func:`joint_limits`.
    """
    cfg = config or PoseCorpusConfig()
    rng = np.random.default_rng(seed)
    grasps = np.stack([named_pose_angles(g) for g in cfg.grasps])  # (G, 15, 3)
    n = cfg.n_samples
    a = rng.integers(0, len(grasps), size=n)
    b = rng.integers(0, len(grasps), size=n)
    t = rng.uniform(0.0, 1.0, size=(n, 1))
    t_digit = np.clip(t + rng.normal(0.0, cfg.digit_jitter, size=(n, 5)), 0.0, 1.0)
    t_joint = np.zeros((n, 15))
    for k, name in enumerate(("index", "middle", "ring", "pinky", "thumb")):
        t_joint[:, list(DIGIT_POSE_ROWS[name])] = t_digit[:, k : k + 1]
    tj = t_joint[:, :, None]
    samples = (1.0 - tj) * grasps[a] + tj * grasps[b]
    noise = np.radians(cfg.noise_deg) * rng.normal(size=samples.shape)
    noise[:, :, 1:] *= 0.5
    coupling = np.radians(cfg.coupling_noise_deg) * rng.normal(size=(n, len(LONG_FINGERS)))
    for k, name in enumerate(LONG_FINGERS):
        # The grasps (and so their interpolations) carry the DIP-PIP coupling; the
        # noise keeps it too, up to a little independent DIP noise.
        pip, dip = DIGIT_POSE_ROWS[name][1], DIGIT_POSE_ROWS[name][2]
        noise[:, dip, 0] = cfg.dip_pip_ratio * noise[:, pip, 0] + coupling[:, k]
    samples = np.concatenate([grasps, samples + noise])
    lim = joint_limits()
    return np.clip(samples, lim[..., 0], lim[..., 1])


@dataclass
class PosePCA:
    """PCA of 45-D axis-angle finger poses.

    Attributes
    ----------
    components : (45, 45) float
        Orthonormal rows, by decreasing variance (MANO's ``hands_components``).
    mean : (45,) float
        Corpus mean (MANO's ``hands_mean``).
    explained_variance : (45,) float
        Variance along each component, rad^2.
    """

    components: np.ndarray
    mean: np.ndarray
    explained_variance: np.ndarray

    def project(self, pose: np.ndarray, ncomps: int) -> np.ndarray:
        """(..., 45) pose -> (..., ncomps) coefficients (relative to the mean)."""
        return (np.asarray(pose) - self.mean) @ self.components[:ncomps].T

    def reconstruct(self, coeffs: np.ndarray) -> np.ndarray:
        """(..., k) coefficients -> (..., 45) pose."""
        coeffs = np.asarray(coeffs)
        return coeffs @ self.components[: coeffs.shape[-1]] + self.mean


def pose_pca(poses: np.ndarray) -> PosePCA:
    """PCA of (n, 45) axis-angle poses; each component's sign makes its largest entry positive."""
    poses = np.asarray(poses, dtype=np.float64)
    mean = poses.mean(axis=0)
    _, s, vt = np.linalg.svd(poses - mean, full_matrices=True)
    signs = np.sign(vt[np.arange(vt.shape[0]), np.argmax(np.abs(vt), axis=1)])
    vt = vt * signs[:, None]
    var = np.zeros(vt.shape[0])
    var[: len(s)] = s**2 / max(len(poses) - 1, 1)
    return PosePCA(components=vt, mean=mean, explained_variance=var)
