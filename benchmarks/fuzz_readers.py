"""Long fuzz run of hpr's readers: many damaged inputs per reader, counted by outcome.

The same fixtures, strategies and property as ``tests/test_fuzz_readers.py`` (both
import ``tests/fuzz_strategies.py``), with many more cases and without stopping at the
first failure: each case ends as ``ok`` (a result), ``HprError`` (one line),
``traceback`` (any other exception, or a multi-line message) or ``hang`` (past the
per-case bound). Prints a table and writes it, with the command, to
``reports/fuzz_readers.md``.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/fuzz_readers.py [--cases 10000] [--readers NAME ...]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fuzz_strategies  # noqa: E402
from fuzz_strategies import READERS, CaseTimeout, run_case  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def fuzz_reader(name: str, cases: int, workspace: Path, seconds: float) -> dict:
    """Run ``cases`` generated cases of one reader; counts, wall time and first failures."""
    reader = READERS[name]
    fixture_dir = workspace / f"{name}-fixture"
    fixture_dir.mkdir()
    fixture = reader.build(fixture_dir)
    outcomes: Counter = Counter()
    failures: dict[str, str] = {}

    @settings(
        max_examples=cases,
        deadline=None,
        database=None,
        phases=[Phase.generate],  # count every case; no shrinking (the test does that)
        suppress_health_check=list(HealthCheck),
    )
    @given(data=st.data())
    def one(data):
        case = data.draw(reader.cases(fixture))
        try:
            read = reader.read(fixture, case, workspace / f"{name}-case")
        except Exception as exc:  # damaging the input failed: the harness's fault, not the reader's
            outcomes["harness"] += 1
            failures.setdefault(f"harness {type(exc).__name__}: {str(exc)[:120]}", repr(case)[:300])
            return
        try:
            outcomes[run_case(read, seconds)] += 1
        except CaseTimeout:
            outcomes["hang"] += 1
            failures.setdefault("hang", repr(case)[:300])
        except Exception as exc:  # the property is broken: record it and go on
            outcomes["traceback"] += 1
            failures.setdefault(f"{type(exc).__name__}: {str(exc)[:120]}", repr(case)[:300])

    start = time.perf_counter()
    one()
    wall = time.perf_counter() - start
    return {"name": name, "outcomes": outcomes, "failures": failures, "wall": wall}


def table(results: list[dict]) -> str:
    lines = [
        "| reader | cases | ok | HprError | tracebacks | hangs | harness errors | wall time (s) | cases/s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        o = r["outcomes"]
        n = sum(o.values())
        lines.append(
            f"| {r['name']} | {n} | {o['ok']} | {o['error']} | {o['traceback']} | {o['hang']} | {o['harness']} | "
            f"{r['wall']:.0f} | {n / r['wall']:.1f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000, help="cases per reader (default 10000)")
    parser.add_argument("--readers", nargs="+", choices=sorted(READERS), default=list(READERS))
    parser.add_argument("--seconds", type=float, default=fuzz_strategies.CASE_SECONDS, help="per-case bound")
    parser.add_argument("--report", type=Path, default=ROOT / "reports" / "fuzz_readers.md")
    args = parser.parse_args(argv)

    results = []
    with tempfile.TemporaryDirectory(prefix="hpr-fuzz-") as tmp:
        for name in args.readers:
            result = fuzz_reader(name, args.cases, Path(tmp), args.seconds)
            results.append(result)
            print(table([result]).splitlines()[-1], flush=True)
    text = table(results)
    print(text)
    failures = [
        f"- {r['name']}: {kind} (first case: `{case}`)" for r in results for kind, case in r["failures"].items()
    ]
    command = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/fuzz_readers.py " + " ".join(
        shlex.quote(a) for a in (argv or sys.argv[1:])
    )
    report = [
        "# Fuzzing the readers",
        "",
        "Damaged inputs (byte flips, truncations, insertions; fields replaced by a wrong type,",
        "a wrong shape, NaN/inf, huge or negative values; keys dropped or added) fed to each",
        "reader. The property: a result, or an `HprError` with a one-line message; never",
        "another exception (a traceback), never past the per-case bound "
        f"({args.seconds:g} s, a hang). Strategies: `tests/fuzz_strategies.py`.",
        "",
        f"Command: `{command.strip()}`",
        "",
        text,
        "",
        "Failures (first case of each kind):" if failures else "No tracebacks and no hangs.",
    ]
    report += failures
    args.report.parent.mkdir(parents=True, exist_ok=True)
    args.report.write_text("\n".join(report) + "\n")
    print(f"wrote {args.report}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
