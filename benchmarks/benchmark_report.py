"""Write reports/benchmark_generation.md from the output of benchmarks/make_benchmark.sh.

    python benchmarks/benchmark_report.py --warm /work/bench_v2_s0 [--split1 /work/bench_v2_s1] \
        [--cold /tmp/bench_cold] [--out reports/benchmark_generation.md]

Reads ``OUT/bench_summary.csv``, ``OUT/bench_objects.csv`` and the ``OUT.time``,
``OUT.check`` and ``OUT.validate`` files the script writes next to ``OUT``, for the
seed-0 split (``--warm``) and, when given, the seed-1 split. Lengths in millimetres.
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


def _display(command: str) -> str:
    """The command as a user types it: ``hpr`` on the PATH, paths relative to the repository."""
    words = command.split()
    words[0] = Path(words[0]).name
    return " ".join(words).replace(str(Path(__file__).resolve().parents[1]) + "/", "")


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


def _split_sections(out: Path, title: str, cold: Path | None = None) -> list[str]:
    warm = _times(out)
    summary = pd.read_csv(out / "bench_summary.csv")
    objects = pd.read_csv(out / "bench_objects.csv")
    check = Path(str(out) + ".check").read_text().rstrip()
    vpath = Path(str(out) + ".validate")
    validate = vpath.read_text().rstrip() if vpath.is_file() else "(not run)"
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
        f"## {title}: `{out}`",
        "",
        "### Command and wall time",
        "",
        "```",
        _display(warm["command"]),
        "```",
        "",
        f"Machine: {warm.get('cpus', '?')} CPU cores, no GPU, shared with other engineers' processes "
        "(load averages over 1, 5 and 15 minutes before and after each run).",
        "",
        "| caches | wall time | exit status | load before | load after |",
        "|---|---|---|---|---|",
        f"| warm (CoACD decompositions and distance grids on disk) | {float(warm['wall_s']) / 60:.1f} min "
        f"({float(warm['wall_s']):.0f} s) | {warm['exit']} | {warm.get('load_before', '?')} "
        f"| {warm.get('load_after', '?')} |",
    ]
    if cold is not None:
        cold = _times(cold)
        files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
        cold_files = sorted(p.relative_to(cold) for p in cold.rglob("*") if p.is_file())
        same = files == cold_files and all((out / f).read_bytes() == (cold / f).read_bytes() for f in files)
        lines.append(
            f"| cold (fresh `HPR_CACHE_DIR`: CoACD, object and hand grids computed) "
            f"| {float(cold['wall_s']) / 60:.1f} min ({float(cold['wall_s']):.0f} s) | {cold['exit']} "
            f"| {cold.get('load_before', '?')} | {cold.get('load_after', '?')} |"
        )
        lines += [
            "",
            f"The cold run wrote {'byte-identical files to' if same else 'files DIFFERENT from'} the warm run's "
            "(the warm run used the caches the cold run had written).",
        ]
    lines += [
        "",
        f"Result: {len(summary)} grasps of {len(objects)} objects, "
        f"{int((objects.grasps_written >= 2).sum())} objects complete.",
        "",
        "### Grasps written (every one held in MuJoCo through its whole trajectory)",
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
        "### Per object",
        "",
        "Candidates polished and accepted by the geometric checks (contacts, <= 2 mm both",
        "ways), then dropped by the static hold test or on every trajectory tried.",
        "",
        _table(objects),
        "",
        "### `hpr data check` on the result",
        "",
        "```",
        check,
        "```",
        "",
        "### `hpr validate` on the result (an independent replay of every grasp read from disk)",
        "",
        "```",
        validate,
        "```",
        "",
    ]
    return lines


HOW_AND_NOTES = [
    "## How the grasps are made (hpr/bench/synthesis.py, hpr/bench/make.py)",
    "",
    "- Four grasp types (cylindrical and spherical power, tripod, four-finger prismatic",
    "  pinch), each an open and a closed hand in joint angles; one closing progress per",
    "  finger keeps the pose within about 1 degree of the 15-D PCA span.",
    "- Power types put the palm on a surface point whose inward thickness fits, fingers",
    "  along the narrowest direction; pinch types align the thumb-fingers axis with an",
    "  antipodal pair and point the wrist to the nearest edge (rims are pinched from above).",
    "- Close until contact (conservative advancement, no tunnelling through thin walls),",
    "  then squeeze 1 mm along the contact normal; rank by a force-closure proxy and the",
    "  contacts' distance to the centre of mass; polish wrist + 15 PCA coefficients with",
    "  Adam, bringing every hand segment the closed hand holds within 20 mm of the surface",
    "  into contact too (the wrap term: several phalanges and the palm touch, as in a real",
    "  grasp); accept with exact distances both ways (<= 2 mm), thumb + 2 other fingers.",
    "- Per object, power (palm) and precision (pinch) grasps in turn, power first, where a",
    "  round found both (Feix et al.'s GRASP taxonomy's top-level classes).",
    "- MuJoCo (validation/): static hold <= 5 mm and <= 5 deg, then trajectories until one",
    "  holds within 10 mm and 10 deg for all 120 frames (up to 3 tries).",
    "",
    "## Notes",
    "",
    "- The bowl (0.9 mm wall) is the hard object: its grasps are rim pinches, and most",
    "  geometric candidates fall out of the hand in the static hold (3 to 5 m in 1 s:",
    "  free fall). Their initial penetration in MuJoCo's geometry (1 to 3 mm; the bowl's",
    "  hulls reach at most 3.9 mm outside the scan) is like that of the rim pinches that",
    "  hold (1.1 to 1.2 mm), so hull bulge does not explain it; why a rim pinch slips is",
    "  not investigated further. The mug's wall is 1.2 to 1.6 mm; both walls are thinner",
    "  than the 1.5 mm distance grid resolves, hence exact distances within 3 mm of the",
    "  surface.",
    "- Determinism: same seed, same caches and same torch thread count (1 by default)",
    "  give byte-identical files (tests/test_bench_make.py). Grids cached by an older",
    "  hpr/geometry/sdf.py differ from fresh ones (the cache key has no builder",
    "  version), and grasps made on them differ too; the grids used here were built by",
    "  the current code (the cold run of 13 Dec 2026 and later runs).",
    "",
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--warm", type=Path, required=True)
    ap.add_argument("--cold", type=Path, default=None)
    ap.add_argument("--split1", type=Path, default=None, help="the seed-1 split (reporting only)")
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "reports" / "benchmark_generation.md"
    )
    args = ap.parse_args()

    lines = [
        "# Benchmark generation: `hpr bench make` on the eight bundled YCB scans",
        "",
        "Made by `benchmarks/make_benchmark.sh` (command, timing, `hpr data check`, `hpr validate`) and",
        "`benchmarks/benchmark_report.py` (this file). The data sets live outside the",
        "repository. What the grasps touch, their ground truth and the noise protocols:",
        "`reports/benchmark.md`.",
        "",
    ]
    lines += _split_sections(args.warm, "split 0 (seed 0: development and tuning)", cold=args.cold)
    if args.split1 is not None:
        lines += _split_sections(args.split1, "split 1 (seed 1: reporting only, never tuned on)")
    lines += HOW_AND_NOTES
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
