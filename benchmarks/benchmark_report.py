"""Write reports/benchmark.md from the output of benchmarks/make_benchmark.sh.

    python benchmarks/benchmark_report.py --warm /work/bench_data [--cold /tmp/bench_cold] \
        [--out reports/benchmark.md]

Reads ``OUT/bench_summary.csv``, ``OUT/bench_objects.csv`` and the ``OUT.time``,
``OUT.check`` files the script writes next to ``OUT``. Lengths in millimetres.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def _times(out: Path) -> dict:
    info = {}
    lines = (Path(str(out) + ".time")).read_text().splitlines()
    info["command"] = lines[0]
    for line in lines[1:]:
        key, _, value = line.partition(" ")
        info[key] = value
    return info


def _table(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    rows = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, r in frame.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f"{v:.2f}" if isinstance(v, float) else str(v))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--warm", type=Path, required=True)
    ap.add_argument("--cold", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "reports" / "benchmark.md")
    args = ap.parse_args()

    warm = _times(args.warm)
    summary = pd.read_csv(args.warm / "bench_summary.csv")
    objects = pd.read_csv(args.warm / "bench_objects.csv")
    check = Path(str(args.warm) + ".check").read_text().rstrip()
    grasps = summary.rename(
        columns={
            "object_name": "object",
            "participant": "k",
            "hand_penetration_mm": "hand in obj (mm)",
            "object_penetration_mm": "obj in hand (mm)",
            "static_displacement_mm": "static disp (mm)",
            "static_rotation_deg": "static rot (deg)",
            "max_drift_mm": "max drift (mm)",
            "max_rotation_drift_deg": "max rot drift (deg)",
            "peak_speed_m_s": "peak speed (m/s)",
            "peak_accel_m_s2": "peak accel (m/s^2)",
            "peak_angular_speed_rad_s": "peak ang speed (rad/s)",
            "force_rms_N": "force RMS (N)",
            "newton_residual_rms_N": "vs m(a-g) RMS (N)",
            "trajectory_tries": "traj tries",
        }
    ).drop(columns=["path", "num_fingers"])
    lines = [
        "# Benchmark generation: `hpr bench make` on the eight bundled YCB scans",
        "",
        "Made by `benchmarks/make_benchmark.sh` (command, timing and `hpr data check`) and",
        "`benchmarks/benchmark_report.py` (this file). The data set itself lives outside the",
        "repository (`/work/bench_data`).",
        "",
        "## Command and wall time",
        "",
        "```",
        warm["command"].replace(str(Path(__file__).resolve().parents[1]) + "/", ""),
        "```",
        "",
        f"Machine: {warm.get('cpus', '?')} CPU cores, no GPU, shared with other processes "
        f"(load average before / after the run: {warm.get('load_before', '?')} / {warm.get('load_after', '?')}).",
        "",
        "| caches | wall time | exit status |",
        "|---|---|---|",
        f"| warm (CoACD decompositions and distance grids on disk) | {float(warm['wall_s']) / 60:.1f} min ({float(warm['wall_s']):.0f} s) | {warm['exit']} |",
    ]
    if args.cold is not None:
        cold = _times(args.cold)
        same = (args.cold / "bench_summary.csv").read_bytes() == (args.warm / "bench_summary.csv").read_bytes()
        lines.append(
            f"| cold (fresh `HPR_CACHE_DIR`: CoACD, object and hand grids computed) | {float(cold['wall_s']) / 60:.1f} min "
            f"({float(cold['wall_s']):.0f} s) | {cold['exit']} |"
        )
        lines += ["", f"The cold run's `bench_summary.csv` is {'byte-identical to' if same else 'DIFFERENT from'} the warm run's."]
    lines += [
        "",
        f"Result: {len(summary)} grasps of {len(objects)} objects, "
        f"{int((objects.grasps_written >= 2).sum())} objects complete.",
        "",
        "## Grasps written (every one held in MuJoCo through its whole trajectory)",
        "",
        "Penetration both ways from exact distances (hand skin samples inside the object;",
        "object vertices inside the hand). Static: hand frozen at frame 0, object released,",
        "1 s under gravity. Drift: simulated against planned centre of mass / orientation",
        "over the 120 frames (4 s) of the trajectory, kept if <= 10 mm and <= 10 deg. Peak",
        "speed and acceleration of the centre of mass from finite differences of the",
        "written poses. Force: the ground-truth hand force (impulse-averaged MuJoCo contact",
        "force) and its RMS difference from Newton's m (a - g) along the planned trajectory.",
        "",
        _table(grasps),
        "",
        "## Per object",
        "",
        "Candidates polished and accepted by the geometric checks (contacts, <= 2 mm both",
        "ways), then dropped by the static hold test or on every trajectory tried.",
        "",
        _table(objects),
        "",
        "## `hpr data check` on the result",
        "",
        "```",
        check,
        "```",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
