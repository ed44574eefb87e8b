"""Exact collision culling for replays: check only hand-object hull pairs that can touch.

A hand of a few dozen convex pieces around an object of a few dozen CoACD hulls has
many pairs whose bounding boxes overlap, of which few touch; MuJoCo runs GJK on every
one of them, and that is most of a replay step (``reports/replay_speed.md``).
While the object keeps its pose relative to each hand body, only pairs that start
close can ever touch. So the replay steps a copy of the scene in which automatic
hand-object collisions are off and the pairs closer than ``margin`` at frame 0 are
explicit contact pairs (with the contact parameters MuJoCo would have mixed),
and it watches how far every point of the object's bounding box has moved relative
to every hand body. Before that exceeds ``margin / 2`` it moves the state into the
full scene and goes on there. Pairs left out were at least ``margin`` apart and
neither moved more than ``margin / 2`` towards the other, so they cannot touch: the
contacts, and therefore the simulation, are those of the full scene.
"""

from __future__ import annotations

import numpy as np

from validation.contact_mixing import mixed_parameters
from validation.sim_warnings import warning_counts

_BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)


def near_pairs(scene, data, margin: float) -> list[tuple[int, int]]:
    """(hand geom, object geom) pairs closer than ``margin`` (metres) in ``data``'s state."""
    import mujoco

    out = []
    for h in scene.hand_geom_ids:
        for o in scene.object_geom_ids:
            if mujoco.mj_geomDistance(scene.model, data, int(h), int(o), margin, None) < margin:
                out.append((int(h), int(o)))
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
        Steps between checks of the relative motion while it is below half the
        allowed ``margin / 2``; past that it is checked at every step, so the motion
        between two checks (one 2 ms step) stays far below the remaining headroom.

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
    """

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
        pairs = near_pairs(scene, data, margin)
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
        self.limit = 0.5 * margin
        oid = scene.object_body_id
        # Bounding box of the object's geoms in its body frame: every object point is
        # a convex combination of its corners, so no point moves further than they do.
        lo, hi = [], []
        m = scene.model
        for g in scene.object_geom_ids:
            rot = _quat_matrix(m.geom_quat[g])
            centre = m.geom_pos[g] + rot @ m.geom_aabb[g, :3]
            ext = np.abs(rot) @ m.geom_aabb[g, 3:]
            lo.append(centre - ext)
            hi.append(centre + ext)
        lo, hi = np.min(lo, axis=0), np.max(hi, axis=0)
        self._corners = 0.5 * (lo + hi) + _BOX_CORNERS * 0.5 * (hi - lo)  # (8, 3) object frame
        self._oid = oid
        self._hands = scene.hand_body_ids
        self._reference = self._relative_corners(self.data)

    @staticmethod
    def _transfer(src, dst, src_model, dst_model) -> None:
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mujoco.mj_stateSize(src_model, spec))
        mujoco.mj_getState(src_model, src, buf, spec)
        mujoco.mj_setState(dst_model, dst, buf, spec)
        mujoco.mj_forward(dst_model, dst)

    def _relative_corners(self, data) -> np.ndarray:
        """(H, 8, 3) the object's box corners in each hand body's frame."""
        ox, om = data.xpos[self._oid], data.xmat[self._oid].reshape(3, 3)
        world = self._corners @ om.T + ox
        hx = data.xpos[self._hands]
        hm = data.xmat[self._hands].reshape(-1, 3, 3)
        return np.einsum("hji,hcj->hci", hm, world[None] - hx[:, None])

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings of the whole run so far (both models)."""
        out = dict(self.earlier_warnings)
        for k, v in warning_counts(self.data).items():
            out[k] = out.get(k, 0) + v
        return out

    def step(self) -> None:
        """One mj_step, switching to the full scene first if culling may stop being exact."""
        import mujoco

        if self.culled:
            self._count += 1
            if self._count >= self._interval:
                self._count = 0
                moved = np.linalg.norm(self._relative_corners(self.data) - self._reference, axis=2).max()
                if not np.isfinite(moved) or moved > self.limit:
                    self.switch()
                elif moved > 0.5 * self.limit:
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


def _quat_matrix(q) -> np.ndarray:
    import mujoco

    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=np.float64))
    return out.reshape(3, 3)
