"""Verdict counts and the PyBullet/MuJoCo agreement."""

from __future__ import annotations

import math

import pytest

from validation.result import ValidationResult
from validation.summary import agreement, protocol_agreement, verdict_summary


def test_verdict_summary_counts_each_verdict():
    results = [
        ValidationResult(name=str(i), verdict=v)
        for i, v in enumerate(["held", "held", "held_by_penetration", "dropped", "failed"])
    ]
    assert verdict_summary(results) == "validated 5 sequence(s): 2 held, 1 held by penetration, 1 dropped, 1 failed"


def test_agreement_counts_verdicts_and_ranks():
    # MuJoCo static test held, its displacement (m), PyBullet's (m, accept < 3 cm).
    held = [1, 1, 0, 0, 1]
    mj = [0.001, 0.002, 4.0, 4.5, 0.003]
    pb = [0.02, 0.004, 0.10, 0.107, 0.05]  # the first two swap ranks; the last verdict disagrees
    a = agreement(held, mj, pb)
    assert (a.compared, a.agree, a.mujoco_held, a.pybullet_held) == (5, 4, 3, 2)
    assert a.agree_share == pytest.approx(0.8)
    assert a.spearman == pytest.approx(0.9)  # 1 - 6 * 2 / (5 * 24)
    assert "4 of 5 verdicts agree (80 %)" in a.line()


def test_agreement_leaves_out_what_did_not_run_and_ranks_blow_ups_last():
    a = agreement([1, 0, 1, 0], [0.001, math.inf, math.nan, 3.0], [0.001, math.inf, 0.01, 0.09])
    assert a.compared == 3 and a.agree == 3 and a.spearman == pytest.approx(1.0)
    assert agreement([1], [0.001], [math.nan]) is None
    assert protocol_agreement([ValidationResult(name="x")]) is None
