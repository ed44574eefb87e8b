"""Dense samples of a hand's skin and their distances to an object.

:class:`HandSamples` puts points on the hand's surface at most about 2 mm apart, each
a fixed combination of vertices (so it follows any pose), labelled with its digit
(:data:`~hpr.hand.model.DIGIT_NAMES`, 5 the palm) and MANO segment;
:func:`finger_minimum` reduces per-sample distances to one per digit and the palm.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.hand.model import DIGIT_JOINTS, DIGIT_NAMES, HandModel


class HandSamples:
    """Points on the hand's surface at most about ``spacing`` apart.

    The vertices, evenly spaced points along every edge and a barycentric grid inside
    every face. Each sample is a fixed convex combination of up to three vertices, so it
    follows any pose and passes gradients to the vertices. Vertices alone are not enough
    to keep the object out of the hand: the built-in hand's palm edges are about 7 mm
    long (fingers 4 mm), and a rim (a mug's, a bowl's) slid between its vertices 8 mm
    deep into a thumb with every vertex outside the object. A rounded rim of radius
    ``r`` entering between samples ``s`` apart reaches at most about ``s^2 / (8 r)``
    into the skin (0.3 mm for ``s = 2`` mm, ``r = 1.5`` mm).

    Parameters
    ----------
    model : HandModel
    spacing : float
        Target distance between samples, metres.

    Attributes
    ----------
    index : (S, 3) long tensor
        Vertices each sample combines.
    weight : (S, 3) float tensor
        Their barycentric weights.
    finger : (S,) long tensor
        Finger owning each sample (0 thumb .. 4 pinky, 5 palm), by blended skinning weight.
    segment : (S,) long tensor
        The MANO joint whose segment owns each sample (0 the palm, then the phalanges).
    """

    def __init__(self, model: HandModel, spacing: float = 0.002, dtype: torch.dtype = torch.float32) -> None:
        v = np.asarray(model.v_template, dtype=np.float64)
        f = np.asarray(model.f, dtype=np.int64)
        nv = v.shape[0]
        index = [np.repeat(np.arange(nv)[:, None], 3, axis=1)]
        weight = [np.tile([1.0, 0.0, 0.0], (nv, 1))]
        edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
        n_e = np.maximum(np.ceil(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) / spacing).astype(np.int64), 1)
        rep = np.repeat(np.arange(len(edges)), n_e - 1)
        if rep.size:
            start = np.repeat(np.cumsum(n_e - 1) - (n_e - 1), n_e - 1)
            frac = (np.arange(rep.size) - start + 1) / n_e[rep]
            index.append(np.stack([edges[rep, 0], edges[rep, 1], edges[rep, 0]], 1))
            weight.append(np.stack([1.0 - frac, frac, np.zeros_like(frac)], 1))
        tri = v[f]
        longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1), axis=1)
        n_f = np.maximum(np.ceil(longest / spacing).astype(np.int64), 1)
        for n in np.unique(n_f):
            pattern = [(i, j, n - i - j) for i in range(1, n) for j in range(1, n - i) if n - i - j >= 1]
            if not pattern:
                continue
            sel = np.flatnonzero(n_f == n)
            pat = np.asarray(pattern, dtype=np.float64) / n
            index.append(np.repeat(f[sel], len(pat), axis=0))
            weight.append(np.tile(pat, (len(sel), 1)))
        idx = np.concatenate(index)
        w = np.concatenate(weight)
        skin = np.einsum("sk,skj->sj", w, np.asarray(model.weights)[idx])
        owner = skin.argmax(1)
        finger = np.full(idx.shape[0], 5, dtype=np.int64)
        for k, name in enumerate(DIGIT_NAMES):
            finger[np.isin(owner, DIGIT_JOINTS[name])] = k
        pos = np.einsum("sk,skc->sc", w, v[idx])
        reach = np.where(w > 0, np.linalg.norm(v[idx] - pos[:, None], axis=-1), 0.0).max(1)
        self.index = torch.as_tensor(idx)
        self.weight = torch.as_tensor(w, dtype=dtype)
        self.finger = torch.as_tensor(finger)
        self.segment = torch.as_tensor(owner)
        # Posing stretches the skin a little: a 25 % margin on the rest-pose reach.
        self.reach = torch.as_tensor(1.25 * reach, dtype=dtype)
        self.vertex_count = nv

    @property
    def count(self) -> int:
        return int(self.index.shape[0])

    def __call__(self, vertices: torch.Tensor) -> torch.Tensor:
        """(B, V, 3) vertices -> (B, S, 3) samples."""
        return (vertices[:, self.index] * self.weight[..., None].to(vertices.dtype)).sum(2)

    def distances(self, dist, vertices: torch.Tensor, near: float = 0.001) -> torch.Tensor:
        """Signed distance of every sample to the object, exact (on the grid) where it matters.

        A distance field is 1-Lipschitz, so a sample's distance is at least its
        vertices' least distance minus its ``reach`` (the farthest of them): samples
        whose bound exceeds ``near`` get the bound, the rest are evaluated.
        Differentiable.

        Parameters
        ----------
        dist : ObjectDistance (or any callable of points)
        vertices : (B, V, 3) tensor
            Object frame.
        near : float
            Metres.

        Returns
        -------
        (B, S) tensor
            Lower bounds above ``near``, distances below.
        """
        dv = dist(vertices)  # (B, V)
        bound = dv[:, self.index].amin(-1) - self.reach.to(dv.dtype)
        b_idx, s_idx = torch.nonzero(bound.detach() < near, as_tuple=True)
        if b_idx.numel() == 0:
            return bound
        pts = (vertices[b_idx[:, None], self.index[s_idx]] * self.weight[s_idx, :, None].to(dv.dtype)).sum(1)
        out = bound.clone()
        out[b_idx, s_idx] = dist(pts)
        return out


def finger_minimum(d: torch.Tensor, finger: torch.Tensor) -> torch.Tensor:
    """(B, S) distances -> (B, 6) minimum per finger (thumb .. pinky, then palm)."""
    out = torch.full((d.shape[0], 6), float("inf"), dtype=d.dtype)
    return out.scatter_reduce(1, finger.expand_as(d), d, reduce="amin")
