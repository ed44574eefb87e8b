"""Project a data-set run's wall time from two `hpr run` folders (issue 17, item 4).

    python benchmarks/run_projection.py RUN_SHORT RUN_LONG [--grasps 1700] [--workers 2]

RUN_SHORT is a run over a whole benchmark (for example the 16 grasps of 120 frames);
RUN_LONG is a run over some of the same grasps at the target length (same grasp names,
for example `hpr bench make --only ... --frames 400`). Per-grasp seconds come from each
run's report.csv (`total_s` = refine + validate + picture). The projection scales the
whole benchmark's mean per-grasp time by the long/short ratio measured on the grasps
both runs share, then divides by the workers (two workers on two cores each run one
torch thread, so their grasps overlap fully; the measured wall of a run is within a
few per cent of the sum of its grasps' times over the workers).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

PARTS = ("refine_s", "validate_s", "picture_s", "total_s")


def load(run: Path) -> pd.DataFrame:
    frame = pd.read_csv(run / "report.csv")
    frame = frame[frame["status"] == "ok"]
    if frame.empty:
        raise SystemExit(f"{run}: no finished grasp in report.csv")
    return frame.set_index("grasp")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("short", type=Path)
    ap.add_argument("long", type=Path)
    ap.add_argument("--grasps", type=int, default=1700, help="grasps in the data set (ContactPose: about 1,700)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    short, long = load(args.short), load(args.long)
    shared = short.index.intersection(long.index)
    if shared.empty:
        raise SystemExit("the two runs share no grasp name")
    frames_short, frames_long = int(short["num_frames"].median()), int(long["num_frames"].median())

    rows = []
    for name, frame in ((f"{frames_short} frames, all {len(short)}", short), (f"{frames_long} frames", long)):
        rows.append({"grasps": name, **{p: frame[p].mean() for p in PARTS}})
    print("mean seconds per grasp (one worker's time)")
    print(pd.DataFrame(rows).round(1).to_string(index=False))

    ratio = (long.loc[shared, "total_s"] / short.loc[shared, "total_s"]).mean()
    print(f"\n{frames_long}/{frames_short}-frame ratio on the {len(shared)} shared grasps: {ratio:.2f}x")
    print(f"refine share at {frames_long} frames: {long['refine_s'].sum() / long['total_s'].sum():.1%}")
    scaled = short["total_s"].mean() * ratio
    direct = long["total_s"].mean()
    for label, per_grasp in (("scaled from the whole benchmark", scaled), ("the long run's own mean", direct)):
        hours = args.grasps * per_grasp / args.workers / 3600
        print(f"{args.grasps} grasps of {frames_long} frames, {args.workers} workers, {label}: {hours:.1f} h")


if __name__ == "__main__":
    main()
