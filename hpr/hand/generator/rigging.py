"""Rigging the built-in hand's mesh: skinning weights, joint regressor, fingertips, shapedirs.

Steps 3 to 5 of the generator (:mod:`hpr.hand.generator`): the arrays that make the
mesh of :mod:`hpr.hand.generator.skin` a MANO-format model (``weights``,
``J_regressor``, ``tip_vertex_ids``, ``shapedirs``).
"""

from __future__ import annotations

import numpy as np

from hpr.hand.generator.config import BuiltinHandConfig
from hpr.hand.generator.skin import HandField, rowdot, segment_distance
from hpr.hand.model import DIGIT_JOINTS, DIGIT_NAMES

#: Half-width of the skinning ramp at each joint of a chain, in multiples of the skin
#: radius there (MCP/CMC, PIP/MCP, DIP/IP). Narrower ramps fold the inner skin at
#: 90 degrees of flexion; wider ones bend the finger like rubber.
RAMP_WIDTH = {"finger": (1.9, 1.6, 1.6), "thumb": (1.2, 1.6, 1.6)}

#: Half-width of the MCP ramp of the fingers, metres (reference hand): 1.6x the 15.5 mm
#: from the joint centre to the palmar skin of the palm below it.
MCP_RAMP_WIDTH = 0.025

#: Softness of the palm's attachment to the finger in front of it, metres.
PALM_FINGER_TEMPERATURE = 0.004

#: Standard deviations of the ten shape factors (fractions of the dimension) behind
#: ``shapedirs``: adult hand length and breadth vary by about 5 % (1 sd).
SHAPE_FACTOR_SD = {
    "scale": 0.05, "palm_length": 0.04, "palm_breadth": 0.05, "thickness": 0.06,
    "digit_thickness": 0.07, "thumb_length": 0.035, "index_length": 0.035,
    "middle_length": 0.035, "ring_length": 0.035, "pinky_length": 0.035,
}  # fmt: skip


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _chain_coordinates(p: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length along a chain polyline (4, 3), nearest segment, and the axis point.

    Before the first joint the first segment is extended backwards (negative arc
    length), so palm points proximal to a finger get a well-defined coordinate.
    """
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    best = np.full(len(p), np.inf)
    seg = np.zeros(len(p), dtype=np.int64)
    for k in range(3):
        dist, _ = segment_distance(p, pts[k], pts[k + 1])
        closer = dist < best
        best = np.where(closer, dist, best)
        seg = np.where(closer, k, seg)
    a, b = pts[seg], pts[seg + 1]
    t = rowdot(p - a, (b - a).T) / lengths[seg] ** 2
    lower = np.where(seg == 0, -np.inf, 0.0)
    upper = np.where(seg == 2, np.inf, 1.0)
    t = np.clip(t, lower, upper)
    arc = starts[seg] + t * lengths[seg]
    axis_pt = a + np.clip(t, 0.0, 1.0)[:, None] * (b - a)
    return arc, seg, axis_pt


def region_membership(verts: np.ndarray, fld: HandField) -> np.ndarray:
    """(V, 6) float: soft membership of each vertex in palm, thumb, index, middle, ring, pinky.

    A softmax of the regions' own field values with a 2 mm temperature: a vertex on a
    finger belongs to it, one in the fillet between finger and palm to both.
    """
    r = fld.regions(verts)
    tau = 0.002 * fld.sk.scale
    q = np.exp(-(r - r.min(axis=1, keepdims=True)) / tau)
    return q / q.sum(axis=1, keepdims=True)


def _vertex_adjacency(n: int, faces: np.ndarray):
    from scipy.sparse import coo_matrix

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    adj = ((adj + adj.T) > 0).astype(np.float64)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return adj, deg


def _line_distance(p: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """(n,) float: distance from points to the infinite line through ab[0] and ab[1]."""
    d = (ab[1] - ab[0]) / np.linalg.norm(ab[1] - ab[0])
    rel = p - ab[0]
    return np.linalg.norm(rel - rowdot(rel, d)[:, None] * d, axis=1)


def _chain_weights(verts: np.ndarray, fld: HandField, digit: str) -> np.ndarray:
    """(V, 16) float: weights from one digit's ramps alone (wrist before its base joint)."""
    sk = fld.sk
    pts = sk.chain_points(digit)
    arc, _, _ = _chain_coordinates(verts, pts)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    at = np.array([0.0, lengths[0], lengths[0] + lengths[1]])
    if digit == "thumb":
        half = np.asarray(RAMP_WIDTH["thumb"]) * sk.radii[digit][:3]
    else:
        half = np.asarray(RAMP_WIDTH["finger"]) * sk.radii[digit][:3]
        # At the knuckle the inner skin is the palm's, farther from the joint.
        half[0] = MCP_RAMP_WIDTH * sk.scale
    c = [_smoothstep((arc - at[i]) / (2.0 * half[i]) + 0.5) for i in range(3)]
    j1, j2, j3 = DIGIT_JOINTS[digit]
    w = np.zeros((len(verts), 16))
    w[:, 0] = 1.0 - c[0]
    w[:, j1] = c[0] * (1.0 - c[1])
    w[:, j2] = c[0] * c[1] * (1.0 - c[2])
    w[:, j3] = c[0] * c[1] * c[2]
    return w


def skinning_weights(verts: np.ndarray, faces: np.ndarray, fld: HandField, cfg: BuiltinHandConfig) -> np.ndarray:
    """Linear-blend-skinning weights (V, 16), rows summing to 1, at most ``max_influences``.

    Along each digit the weights are products of smooth ramps centred on its joints
    (:data:`RAMP_WIDTH`), blended by :func:`region_membership`; the palm belongs to
    the wrist joint. They are then diffused over the surface graph
    (``weight_smoothing_steps`` half-steps towards the neighbour mean), cut to the
    largest ``max_influences`` and renormalised.
    """
    sk = fld.sk
    q = region_membership(verts, fld)
    chains = {digit: _chain_weights(verts, fld, digit) for digit in DIGIT_NAMES}
    # Palm vertices near the knuckles follow the ramp of the finger in front of them
    # (by distance to its axis line), so the palmar pad bends with a flexed finger.
    fingers = [d for d in DIGIT_NAMES if d != "thumb"]
    lateral = np.stack([_line_distance(verts, sk.chain_points(d)[:2]) for d in fingers], axis=1)
    nu = np.exp(-(lateral - lateral.min(axis=1, keepdims=True)) / (PALM_FINGER_TEMPERATURE * sk.scale))
    nu /= nu.sum(axis=1, keepdims=True)
    w = q[:, :1] * sum(nu[:, i : i + 1] * chains[d] for i, d in enumerate(fingers))
    for k, digit in enumerate(DIGIT_NAMES, start=1):
        w += q[:, k : k + 1] * chains[digit]
    adj, deg = _vertex_adjacency(len(verts), faces)
    for _ in range(cfg.weight_smoothing_steps):
        w = 0.5 * w + 0.5 * (adj @ w) / deg[:, None]
    # Keep the largest influences (ties broken by joint index, for determinism).
    order = np.argsort(-w, axis=1, kind="stable")
    cut = np.zeros_like(w)
    rows = np.arange(len(w))[:, None]
    top = order[:, : cfg.max_influences]
    cut[rows, top] = w[rows, top]
    cut[cut < 1e-4] = 0.0
    return cut / cut.sum(axis=1, keepdims=True)


def joint_regressor(verts: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(16, V) float: non-negative rows summing to 1 with ``J_regressor @ verts == joints``.

    Each row spreads over the vertices around its joint (within 1.25x the distance to
    the nearest vertex plus 2 mm, widened until the joint lies inside their convex
    hull) and is the most uniform such affine combination (bounded least squares).
    """
    from scipy.optimize import lsq_linear

    out = np.zeros((16, len(verts)))
    for j in range(16):
        d = np.linalg.norm(verts - joints[j], axis=1)
        radius = 1.25 * d.min() + 0.002
        for _ in range(20):
            sel = np.nonzero(d < radius)[0]
            rel = (verts[sel] - joints[j]).T  # (3, k)
            k = len(sel)
            big = 1e3 / max(float(np.abs(rel).max()), 1e-9)
            a = np.vstack([big * rel, 1e3 * np.ones((1, k)), np.eye(k)])
            b = np.concatenate([np.zeros(3), [1e3], np.full(k, 1.0 / k)])
            sol = lsq_linear(a, b, bounds=(0.0, np.inf), method="bvls").x
            sol = sol / sol.sum()
            if np.linalg.norm(rel @ sol) < 1e-7:
                break
            radius *= 1.2
        else:  # pragma: no cover - the skeleton always lies inside the skin
            raise RuntimeError(f"joint {j} is not inside the skin")
        out[j, sel] = sol
    return out


def tip_vertex_ids(verts: np.ndarray, fld: HandField) -> np.ndarray:
    """(5,) int: the vertex farthest along each digit's last segment (thumb .. pinky)."""
    q = region_membership(verts, fld)
    ids = []
    for k, digit in enumerate(DIGIT_NAMES, start=1):
        pts = fld.sk.chain_points(digit)
        d = pts[3] - pts[2]
        score = rowdot(verts - pts[2], d / np.linalg.norm(d))
        score[np.argmax(q, axis=1) != k] = -np.inf
        ids.append(int(np.argmax(score)))
    return np.asarray(ids, dtype=np.int64)


def shape_factor_fields(verts: np.ndarray, fld: HandField) -> dict[str, np.ndarray]:
    """Displacement (V, 3) of each vertex per unit (fractional) change of each shape factor.

    Factors (see :data:`SHAPE_FACTOR_SD`): overall scale about the wrist; palm length
    (the fingers ride on the MCP line, the thumb on its CMC joint); palm breadth
    (fingers and thumb move sideways with their base joints); hand thickness
    (dorsal-palmar, about each digit's axis height); digit thickness (radially about
    each digit's axis); and the length of each digit (each segment scaled about its
    proximal joint).
    """
    sk = fld.sk
    q = region_membership(verts, fld)
    n = len(verts)
    mcp = {d: sk.chain_points(d)[0] for d in DIGIT_NAMES}
    fingers = [d for d in DIGIT_NAMES if d != "thumb"]
    line_z = np.array([mcp[d][2] for d in fingers])
    line_x = np.array([mcp[d][0] for d in fingers])
    order = np.argsort(line_z)
    mcp_x_at = np.interp(verts[:, 2], line_z[order], line_x[order])

    fields = {k: np.zeros((n, 3)) for k in SHAPE_FACTOR_SD}
    fields["scale"] = verts.copy()
    palm = q[:, 0:1]
    fields["palm_length"][:, 0] += palm[:, 0] * np.clip(verts[:, 0], 0.0, mcp_x_at)
    fields["palm_breadth"][:, 2] += palm[:, 0] * verts[:, 2]
    fields["thickness"][:, 1] += palm[:, 0] * verts[:, 1]
    for k, digit in enumerate(DIGIT_NAMES, start=1):
        qd = q[:, k]
        base = mcp[digit]
        pts = sk.chain_points(digit)
        fields["palm_length"][:, 0] += qd * np.clip(base[0], 0.0, None)
        fields["palm_breadth"][:, 2] += qd * base[2]
        fields["thickness"][:, 1] += qd * (verts[:, 1] - base[1])
        arc, _, axis_pt = _chain_coordinates(verts, pts)
        fields["digit_thickness"] += qd[:, None] * (verts - axis_pt)
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        disp = np.zeros((n, 3))
        for s in range(3):
            along = np.clip(arc - starts[s], 0.0, lengths[s] if s < 2 else None)
            disp += along[:, None] * ((pts[s + 1] - pts[s]) / lengths[s])
        fields[f"{digit}_length"] += qd[:, None] * disp
    return fields


def shape_directions(verts: np.ndarray, fld: HandField, num_betas: int = 10) -> np.ndarray:
    """(V, 3, num_betas) float: PCA of the shape factors, scaled to one standard deviation.

    The population covariance of vertex positions is sum_k sd_k^2 D_k D_k^T for the
    factor fields D_k; its principal directions times their standard deviations are
    the blend shapes, so each beta ~ N(0, 1). Signs: the largest entry of each is positive.
    """
    fields = shape_factor_fields(verts, fld)
    cols = np.stack([SHAPE_FACTOR_SD[k] * fields[k].ravel() for k in SHAPE_FACTOR_SD], axis=1)
    u, s, _ = np.linalg.svd(cols, full_matrices=False)
    dirs = u[:, :num_betas] * s[:num_betas]
    signs = np.sign(dirs[np.argmax(np.abs(dirs), axis=0), np.arange(dirs.shape[1])])
    dirs = dirs * signs
    return dirs.reshape(len(verts), 3, -1)
