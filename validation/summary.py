"""What ``hpr validate`` prints and reports/validation.md tabulates: verdict counts, and
how far the field's PyBullet protocol agrees with MuJoCo's static hold test."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from validation.result import SIM_DISPLACEMENT_ACCEPT, ValidationResult

VERDICTS = ("held", "held_by_penetration", "dropped", "failed")


def verdict_counts(verdicts: Iterable[str]) -> dict[str, int]:
    """How many of each verdict (every name of :data:`VERDICTS`, zeros included)."""
    counts = Counter(verdicts)
    return {v: int(counts.get(v, 0)) for v in VERDICTS}


def verdict_summary(results: Sequence[ValidationResult]) -> str:
    """One line: ``validated N sequence(s): a held, b held by penetration, c dropped, d failed``."""
    c = verdict_counts(r.verdict or ("failed" if r.status != "ok" else "dropped") for r in results)
    return (
        f"validated {len(results)} sequence(s): {c['held']} held, {c['held_by_penetration']} held by penetration, "
        f"{c['dropped']} dropped, {c['failed']} failed"
    )


@dataclass
class ProtocolAgreement:
    """PyBullet's simulation displacement against MuJoCo's static hold test.

    Attributes
    ----------
    compared : int
        Sequences with both numbers.
    agree : int
        ... whose verdicts agree (PyBullet: below 3 cm; MuJoCo: static test held).
    mujoco_held, pybullet_held : int
        ... held by each.
    spearman : float
        Rank correlation of the two displacements (NaN below 3 sequences or for
        constant input).
    accept : float
        PyBullet's pass threshold, metres.
    """

    compared: int
    agree: int
    mujoco_held: int
    pybullet_held: int
    spearman: float
    accept: float = SIM_DISPLACEMENT_ACCEPT

    @property
    def agree_share(self) -> float:
        return self.agree / self.compared if self.compared else math.nan

    def line(self, label: str = "PyBullet protocol (ObMan/GraspTTA)") -> str:
        rho = "n/a" if math.isnan(self.spearman) else f"{self.spearman:.2f}"
        return (
            f"{label}, passing below {self.accept * 100:g} cm, against MuJoCo's static test: "
            f"{self.agree} of {self.compared} verdicts agree ({100 * self.agree_share:.0f} %); held "
            f"{self.pybullet_held} vs {self.mujoco_held}; Spearman {rho} between the displacements"
        )


def agreement(
    static_held, static_displacement, sim_displacement, *, accept: float = SIM_DISPLACEMENT_ACCEPT
) -> ProtocolAgreement | None:
    """Compare per-sequence arrays (flags, metres, metres); None when nothing compares.

    PyBullet holds where its displacement is below ``accept`` (metres; GraspTTA's 3 cm).

    Sequences where either displacement is missing (NaN: not run, or not simulated)
    are left out; an infinite displacement (a simulation that blew up) ranks last.
    """
    from scipy.stats import spearmanr

    held = np.asarray(static_held, dtype=float)
    mj = np.asarray(static_displacement, dtype=float)
    pb = np.asarray(sim_displacement, dtype=float)
    both = ~np.isnan(mj) & ~np.isnan(pb) & ~np.isnan(held)
    if not both.any():
        return None
    held, mj, pb = held[both] > 0.5, mj[both], pb[both]
    pb_held = pb < accept
    rho = math.nan
    mj_ranked, pb_ranked = np.nan_to_num(mj, posinf=1e9), np.nan_to_num(pb, posinf=1e9)  # a blow-up ranks last
    if both.sum() >= 3 and np.ptp(mj_ranked) > 0 and np.ptp(pb_ranked) > 0:
        rho = float(spearmanr(mj_ranked, pb_ranked).statistic)
    return ProtocolAgreement(
        compared=int(both.sum()),
        agree=int((held == pb_held).sum()),
        mujoco_held=int(held.sum()),
        pybullet_held=int(pb_held.sum()),
        spearman=rho,
        accept=accept,
    )


def protocol_agreement(results: Sequence[ValidationResult]) -> ProtocolAgreement | None:
    """:func:`agreement` of validation results (None unless PyBullet ran on some)."""
    return agreement(
        [math.nan if r.static_held is None else float(r.static_held) for r in results],
        [r.static_displacement for r in results],
        [r.sim_displacement for r in results],
    )
