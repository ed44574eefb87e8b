"""PyBullet with settings matched to MuJoCo's static test: how much of the protocols'
disagreement is settings, and how much engine and hulls.

For each sequence of a validated folder (``hpr validate ... --pybullet`` wrote its
``validation.csv``), rerun the PyBullet test with
:func:`validation.pybullet_protocol.matched_settings` (combined friction 2 as in hpr's
MuJoCo scene, the object's own mass, no bounce, 1 s) and compare with MuJoCo's static
test at MuJoCo's 5 cm. The published protocol's agreement is printed beside it.

Usage (repository root)::

    python benchmarks/pybullet_matched.py INPUT VALIDATED_DIR [--poses initial]

INPUT is what ``hpr validate`` was given (a data set or a results folder).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.commands.validate import load_inputs
from hpr.hand.loading import load_hand_model
from validation.hand_parts import pose_hand
from validation.pybullet_protocol import matched_settings, simulation_displacement
from validation.replay import ReplayConfig
from validation.summary import agreement
from validation.validate import _safe_name


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("input")
    ap.add_argument("validated")
    ap.add_argument("--poses", default="refined", choices=("refined", "initial"))
    args = ap.parse_args(argv)
    table = pd.read_csv(Path(args.validated) / "validation.csv").set_index("name")
    hand = load_hand_model("builtin")
    matched = {}
    for item in load_inputs(args.input, poses=args.poses):
        seq, _ = item.load()
        name = _safe_name(seq.name)
        posed = pose_hand(hand, seq, [0])
        settings = matched_settings(seq.object.mass)
        matched[name] = simulation_displacement(seq, posed.vertices[0], posed.faces, settings).displacement
    table["matched_cm"] = pd.Series(matched) * 100
    hold = ReplayConfig().hold_translation
    static = table["static_held"]
    published = agreement(static, table["static_displacement_cm"] / 100, table["sim_displacement_cm"] / 100)
    same = agreement(static, table["static_displacement_cm"] / 100, table["matched_cm"] / 100, accept=hold)
    print(f"{args.validated}: published {published.line() if published else 'n/a'}")
    print(
        f"{args.validated}: "
        f"{same.line('PyBullet with matched settings (friction 2, own mass, 1 s)') if same else 'n/a'}"
    )
    both = static.notna()
    differ = both & ((table["matched_cm"] < hold * 100) != (static > 0.5))
    cols = [
        "verdict",
        "static_displacement_cm",
        "sim_displacement_cm",
        "matched_cm",
        "penetration_depth_mm",
        "sim_hull_bulge_mm",
    ]
    if differ.any():
        print(table.loc[differ, [c for c in cols if c in table]].round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
