"""Hand-object contacts of a simulated state: what a replay records per frame
(:class:`FrameContacts`) and how they are read from MuJoCo's ``mjData``.

Contact forces: ``mj_contactForce`` gives a contact's force in its contact frame
(normal first); rows of ``contact.frame`` are that frame's axes in world
coordinates, so the world force is ``frame.T @ f[:3]``. MuJoCo's contact normal points
from ``geom[0]`` to ``geom[1]`` and the force is the one acting on ``geom[1]``'s
body; for the object as ``geom[0]`` the sign flips.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FrameContacts:
    """Hand-object contacts at one frame.

    Attributes
    ----------
    position_world : (n, 3) float
    position_object : (n, 3) float
        The same points in the object's frame (simulated pose), metres.
    force_world : (n, 3) float
        Force of the hand on the object at each contact, world frame, newtons.
    depth : (n,) float
        Penetration depth (positive inside), metres.
    hand_geoms : (k,) int
        Hand geoms touching the object.
    hand_geom_pos, hand_geom_mat : (k, 3), (k, 3, 3) float
        Their world poses (MuJoCo geom frames).
    object_pos, object_mat : (3,), (3, 3) float
        The object's simulated pose.
    """

    position_world: np.ndarray
    position_object: np.ndarray
    force_world: np.ndarray
    depth: np.ndarray
    hand_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    hand_geom_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    hand_geom_mat: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    object_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    object_mat: np.ndarray = field(default_factory=lambda: np.eye(3))


class ContactReader:
    """Hand-object contacts of the current state, force on the object in world frame."""

    def __init__(self, scene) -> None:
        ngeom = scene.model.ngeom
        self.is_obj = np.zeros(ngeom, dtype=bool)
        self.is_obj[scene.object_geom_ids] = True
        self.is_hand = np.zeros(ngeom, dtype=bool)
        self.is_hand[scene.hand_geom_ids] = True
        self.model = scene.model
        self.buf = np.zeros(6)
        import mujoco

        self.elliptic = int(scene.model.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)

    def read(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (n, 3), forces on the object (n, 3), depths (n,) of hand-object contacts."""
        return self.read_all(data)[:3]

    def read_all(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`read`, plus the (k,) hand geoms in contact."""
        import mujoco

        ncon = data.ncon
        none = np.zeros(0, dtype=np.int64)
        if ncon == 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), none
        con = data.contact
        geom = np.asarray(con.geom)[:ncon]
        g0_obj, g1_obj = self.is_obj[geom[:, 0]], self.is_obj[geom[:, 1]]
        pair = (g0_obj & self.is_hand[geom[:, 1]]) | (g1_obj & self.is_hand[geom[:, 0]])
        pair &= np.asarray(con.efc_address)[:ncon] >= 0  # excluded/inactive contacts carry no force
        idx = np.flatnonzero(pair)
        if idx.size == 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), none
        frames = np.asarray(con.frame)[:ncon][idx].reshape(-1, 3, 3)
        local = np.zeros((idx.size, 3))
        if self.elliptic:
            # Elliptic cones store a contact's force in its own frame, normal first:
            # what mj_contactForce returns, read for all contacts at once.
            adr = np.asarray(con.efc_address)[:ncon][idx]
            dim = np.asarray(con.dim)[:ncon][idx]
            efc = data.efc_force
            local[:, 0] = efc[adr]
            full = dim >= 3
            local[full, 1] = efc[adr[full] + 1]
            local[full, 2] = efc[adr[full] + 2]
        else:
            for row, i in enumerate(idx):
                mujoco.mj_contactForce(self.model, data, int(i), self.buf)
                local[row] = self.buf[:3]
        world = np.einsum("nij,ni->nj", frames, local)
        # The force acts on geom[1]'s body; flip it where the object is geom[0].
        world[g0_obj[idx]] *= -1.0
        pos = np.asarray(con.pos)[:ncon][idx].copy()
        depth = -np.asarray(con.dist)[:ncon][idx]
        hand = np.unique(np.where(g0_obj[idx], geom[idx, 1], geom[idx, 0]))
        return pos, world, depth, hand
