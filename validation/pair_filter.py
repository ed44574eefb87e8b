"""Exact collision culling for replays: check only hand-object hull pairs that can touch.

A hand of a few dozen convex pieces around an object of a few dozen CoACD hulls has
many pairs whose bounding boxes overlap, of which few touch; MuJoCo runs GJK on every
one of them, and that is most of a replay step (``reports/replay_speed.md``).
While the object keeps its pose relative to each hand body, only pairs that start
close can ever touch. So the replay steps a copy of the scene in which automatic
hand-object collisions are off and the pairs closer than ``margin`` at frame 0 are
explicit contact pairs (with the contact parameters MuJoCo would have mixed).

Every pair left out has a budget: its distance at frame 0, less its contact margin
and gap and less ``margin / 2`` of headroom. The distance between two convex hulls
shrinks by at most how far the object hull's points move in the hand body's frame,
which is at most how far the centre of its bounding box moves plus the box's radius
times the chord of the angle the object turned through in that frame
(:meth:`Stepper.moved`). The stepper watches that for every hand body and object
hull; before any pair's movement exceeds its budget it moves the state into the full
scene and goes on there. So, as long as nothing moves ``margin / 2`` between two
checks (see ``check_every``), a pair left out never comes within its contact distance
while it is left out: the contacts, and therefore the simulation, are those of the
full scene. Pairs far apart at frame 0 have large budgets, so a large object that
turns a little in the hand (its far end sweeping centimetres) stays culled.
"""

from __future__ import annotations

import numpy as np

from hpr.geometry.rotations import quat_wxyz_to_matrix_np
from validation.contact_mixing import mixed_parameters
from validation.sim_warnings import warning_counts


def pair_distances(scene, data, cap: float) -> np.ndarray:
    """(g, k) distance of every hand geom from every object geom in ``data``'s state, metres.

    Distances of ``cap`` or more read as ``cap`` (a lower bound is all culling needs).
    Rows follow ``scene.hand_geom_ids``, columns ``scene.object_geom_ids``.
    """
    import mujoco

    out = np.empty((len(scene.hand_geom_ids), len(scene.object_geom_ids)))
    for i, h in enumerate(scene.hand_geom_ids):
        for j, o in enumerate(scene.object_geom_ids):
            out[i, j] = min(mujoco.mj_geomDistance(scene.model, data, int(h), int(o), cap, None), cap)
    return out


def filtered_model(scene, pairs: list[tuple[int, int]]):
    """The scene's model with automatic hand-object collisions replaced by ``pairs``.

    Each explicit pair gets the parameters MuJoCo would mix for an automatic contact
    of its two geoms (:func:`validation.contact_mixing.mixed_parameters`), so the
    contacts, and the simulation, stay those of the full scene on every MuJoCo
    version hpr supports.
    """
    import mujoco

    m = scene.model
    spec = scene.spec.copy()
    names = {}
    for g in list(scene.hand_geom_ids) + list(scene.object_geom_ids):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))
        names[int(g)] = name
        geom = spec.geom(name)
        geom.contype = 0
        geom.conaffinity = 0
    for k, (a, b) in enumerate(pairs):
        mixed = mixed_parameters(m, a, b)
        pair = spec.add_pair(
            name=f"near_{k}",
            geomname1=names[a],
            geomname2=names[b],
            condim=mixed.condim,
            friction=mixed.friction,
            solref=mixed.solref,
            solimp=mixed.solimp,
            margin=mixed.margin,
            gap=mixed.gap,
        )
        if mixed.adhesion:
            pair.adhesion = mixed.adhesion
    fast = spec.compile()
    copy_options(m, fast)
    return fast


def copy_options(src, dst) -> None:
    """Copy every writable solver option (timestep, gravity, flags, ...) from one model to another."""
    for name in dir(src.opt):
        if name.startswith("_"):
            continue
        value = getattr(src.opt, name)
        if callable(value):
            continue
        try:
            setattr(dst.opt, name, value)
        except (AttributeError, TypeError):
            continue


class Stepper:
    """Steps a replay, with pair culling while it is exact, then the full scene.

    Parameters
    ----------
    scene : Scene
    data : mujoco.MjData
        Of ``scene.model``, at the initial state (derived quantities computed).
    margin : float or None
        Pairs closer than this at the start are kept (metres); None: no culling.
    check_every : int
        Steps between checks of the relative motion while every pair has more than
        ``margin / 4`` of its budget left; past that it is checked at every step, so
        the motion between two checks (one 2 ms step) stays far below the ``margin / 2``
        of headroom each budget keeps.

    Attributes
    ----------
    model, data
        The model and data being stepped now (read contacts and poses from ``data``).
    culled : bool
        True while the culled model is in use.
    switched_at : float or None
        Simulation time when the replay moved to the full scene.
    earlier_warnings : dict of str to int
        MuJoCo warnings raised in the culled model before the switch.
    budget : (H, k) float
        How far each object geom's bounding box may move in each hand body's frame
        (rows follow ``scene.hand_body_ids``) before the full scene takes over, metres;
        inf where every pair of the two is kept.
    """

    #: Distances at frame 0 are measured up to this far (metres); farther pairs count as
    #: this far, which only makes their budget smaller than it could be.
    DISTANCE_CAP = 0.1

    def __init__(self, scene, data, *, margin: float | None, check_every: int = 4) -> None:
        import mujoco

        self.scene = scene
        self.model, self.data = scene.model, data
        self.culled = False
        self.switched_at = None
        self.earlier_warnings: dict[str, int] = {}
        self.check_every = max(1, int(check_every))
        self._interval = self.check_every
        self._count = 0
        if margin is None or margin <= 0:
            return
        m = scene.model
        hand_geoms, object_geoms = np.asarray(scene.hand_geom_ids), np.asarray(scene.object_geom_ids)
        distance = pair_distances(scene, data, max(self.DISTANCE_CAP, margin))
        near = distance < margin
        pairs = [(int(hand_geoms[i]), int(object_geoms[j])) for i, j in zip(*np.nonzero(near))]
        cache = scene.culled_models
        key = (round(margin, 9), tuple(pairs))
        if key not in cache:
            cache[key] = filtered_model(scene, pairs)
        fast = cache[key]
        copy_options(scene.model, fast)
        fast_data = mujoco.MjData(fast)
        self._transfer(data, fast_data, scene.model, fast)
        self.model, self.data = fast, fast_data
        self.culled = True
        # A pair left out makes contact within its mixed margin + gap (contact_mixing).
        reach = (m.geom_margin[hand_geoms][:, None] + m.geom_margin[object_geoms][None, :]) + np.maximum(
            m.geom_gap[hand_geoms][:, None] + m.geom_gap[object_geoms][None, :], 0.0
        )
        self._headroom = 0.5 * margin
        allowed = np.where(near, np.inf, distance - reach - self._headroom)
        body_row = {int(b): r for r, b in enumerate(scene.hand_body_ids)}
        rows = np.array([body_row[int(m.geom_bodyid[g])] for g in hand_geoms])
        self.budget = np.full((len(scene.hand_body_ids), len(object_geoms)), np.inf)
        np.minimum.at(self.budget, rows, allowed)
        self._watched = np.isfinite(self.budget).any()
        # Each object geom's bounding box, as a centre in the object body's frame and the
        # radius of the sphere round the box.
        rotations = quat_wxyz_to_matrix_np(m.geom_quat[object_geoms])
        self._centres = m.geom_pos[object_geoms] + np.einsum("gij,gj->gi", rotations, m.geom_aabb[object_geoms, :3])
        self._radii = np.linalg.norm(m.geom_aabb[object_geoms, 3:], axis=1)
        self._oid = scene.object_body_id
        self._hands = scene.hand_body_ids
        self._reference = self._relative_pose(self.data)

    @staticmethod
    def _transfer(src, dst, src_model, dst_model) -> None:
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mujoco.mj_stateSize(src_model, spec))
        mujoco.mj_getState(src_model, src, buf, spec)
        mujoco.mj_setState(dst_model, dst, buf, spec)
        mujoco.mj_forward(dst_model, dst)

    def _relative_pose(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(H, 3, 3) the object's orientation and (H, k, 3) its geoms' centres in each hand body's frame."""
        ox, om = data.xpos[self._oid], data.xmat[self._oid].reshape(3, 3)
        hx = data.xpos[self._hands]
        hm = data.xmat[self._hands].reshape(-1, 3, 3)
        centres = (self._centres @ om.T + ox)[None] - hx[:, None]  # (H, k, 3) world offsets
        return np.matmul(hm.transpose(0, 2, 1), om), np.matmul(centres, hm)

    def moved(self) -> np.ndarray:
        """(H, k) how far any point of each object geom's box has moved in each hand body's frame, at most.

        A point at ``q`` from its geom's centre moves by the centre's displacement plus at
        most ``|R R0^T - I| |q|``, where ``|R R0^T - I| = 2 sin(theta / 2) = sqrt(3 - tr(R R0^T))``
        for the rotation ``theta`` between the two relative orientations.
        """
        rot, centres = self._relative_pose(self.data)
        rot0, centres0 = self._reference
        trace = np.einsum("hij,hij->h", rot, rot0)
        spin = np.sqrt(np.maximum(3.0 - trace, 0.0))  # (H,)
        return np.linalg.norm(centres - centres0, axis=2) + spin[:, None] * self._radii[None]

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings of the whole run so far (both models)."""
        out = dict(self.earlier_warnings)
        for k, v in warning_counts(self.data).items():
            out[k] = out.get(k, 0) + v
        return out

    def step(self) -> None:
        """One mj_step, switching to the full scene first if culling may stop being exact."""
        import mujoco

        if self.culled and self._watched:
            self._count += 1
            if self._count >= self._interval:
                self._count = 0
                moved = self.moved()
                if not np.isfinite(moved).all() or (moved > self.budget).any():
                    self.switch()
                elif (moved > self.budget - 0.5 * self._headroom).any():
                    self._interval = 1
        mujoco.mj_step(self.model, self.data)

    def switch(self) -> None:
        """Continue in the full scene from the current state."""
        import mujoco

        self.earlier_warnings = warning_counts(self.data)
        full = mujoco.MjData(self.scene.model)
        self._transfer(self.data, full, self.model, self.scene.model)
        self.switched_at = float(full.time)
        self.model, self.data = self.scene.model, full
        self.culled = False
