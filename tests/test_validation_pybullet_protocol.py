"""The ObMan/GraspTTA simulation-displacement protocol in PyBullet."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from hpr.errors import HprError
from hpr.testing import pinch_grasp
from validation.controls import remove_hand
from validation.hand_parts import pose_hand

pytest.importorskip("pybullet")

from validation.pybullet_protocol import ProtocolSettings, simulation_displacement, vhacd_hulls


def _frame0(hand, seq):
    posed = pose_hand(hand, seq, np.array([0]))
    return posed.vertices[0], posed.faces


def test_a_free_object_falls_as_35_steps_of_1_240_s_say(tmp_path):
    hand, seq = pinch_grasp(mass=0.3)
    gone = remove_hand(seq)
    out = simulation_displacement(gone, *_frame0(hand, gone), cache_dir=tmp_path)
    # Semi-implicit Euler from rest: g dt^2 n (n + 1) / 2 = 10.72 cm (Bullet's default
    # damping of 0.04 / s takes off a fraction of a per cent); the 1 kg of the protocol
    # (not the fixture's 0.3 kg) does not change a fall.
    n, dt = 35, 1 / 240
    assert out.displacement == pytest.approx(9.8 * dt**2 * n * (n + 1) / 2, rel=0.01)
    assert np.allclose((out.end - out.start)[[0, 2]], 0, atol=1e-6) and out.end[1] < out.start[1]


def test_the_down_direction_is_the_sequences_gravity(tmp_path):
    hand, seq = pinch_grasp(gravity=(9.8, 0.0, 0.0))
    gone = remove_hand(seq)
    out = simulation_displacement(gone, *_frame0(hand, gone), cache_dir=tmp_path)
    assert (out.end - out.start)[0] > 0.1


def test_a_squeezing_pinch_holds_below_3_cm(tmp_path):
    hand, seq = pinch_grasp(penetration=0.002)
    out = simulation_displacement(seq, *_frame0(hand, seq), cache_dir=tmp_path)
    assert out.displacement < 0.03
    assert out.num_hulls >= 1
    assert 0.0 <= out.hull_bulge < 0.002  # a box is convex: its hulls hug it


def test_hulls_are_cached(tmp_path):
    _, seq = pinch_grasp()
    v, f = seq.object.vertices, seq.object.faces
    first, n1 = vhacd_hulls(v, f, ProtocolSettings(), cache_dir=tmp_path)
    stamp = first.stat().st_mtime_ns
    second, n2 = vhacd_hulls(v, f, ProtocolSettings(), cache_dir=tmp_path)
    assert first == second and n1 == n2 and second.stat().st_mtime_ns == stamp
    assert list(tmp_path.iterdir()) == [first]  # no temporary left beside it


def test_without_pybullet_it_is_one_line(monkeypatch):
    from validation import pybullet_protocol

    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(HprError, match=r"pip install 'hpr\[pybullet\]'"):
        pybullet_protocol.pybullet_module()
