"""Every bad-input case of the "bad input" issue, run through the real ``hpr`` command.

For each case the script builds the bad input in a fresh folder, runs ``hpr`` as a
user would (a subprocess, with a time limit), and records the exit code, the first
line printed, whether a Python traceback appeared, and the files left in the
case's output location. It writes ``reports/bad_input.md`` (the table) and exits 1
if any case gave a traceback, a hang, an exit code other than the expected one, or
left a file where none should be.

Usage (about 5 minutes on 2 cores; it makes its own two-grasp data set first)::

    python benchmarks/bad_input_report.py [--dataset DIR] [--out reports/bad_input.md]

Some cases need root (a read-only and a full file system are tmpfs mounts); where
mounting is refused they are reported as skipped.
"""

from __future__ import annotations

import argparse
import contextlib
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HPR = [sys.executable, "-m", "hpr.cli"]
#: Seconds a case may run before it counts as a hang.
TIME_LIMIT = 240
#: Processes a case started in the background (stopped after the case).
BACKGROUND: list[subprocess.Popen] = []


def _bench_make_on_objs(w: Path) -> tuple[list[str], Path]:
    """`hpr bench make` on the meshes of ``w/objs`` (25 frames, into ``w/o``), and its output folder."""
    out = w / "o"
    return [*HPR, "bench", "make", "--objects", str(w / "objs"), "--frames", "25", "--out", str(out), "--quiet"], out


@dataclass
class Case:
    """One row of the table: ``setup(work) -> (argv, watched folder or None)``."""

    name: str
    why: str
    expect: int
    setup: Callable[[Path], tuple[list[str], Path | None]]
    #: Files the case may leave in the watched folder (glob patterns relative to it):
    #: the outputs of the items that succeed.
    allowed_files: tuple[str, ...] = ()
    needs_mount: bool = False
    env: dict[str, str] = field(default_factory=dict)


@dataclass
class Outcome:
    case: Case
    command: str
    exit_code: int | None
    first_line: str
    traceback: bool
    hang: bool
    files_left: list[str]
    seconds: float
    skipped: str = ""

    @property
    def ok(self) -> bool:
        if self.skipped:
            return True
        stray = [f for f in self.files_left if not any(fnmatch.fnmatch(f, p) for p in self.case.allowed_files)]
        return not self.traceback and not self.hang and self.exit_code == self.case.expect and not stray


# ----------------------------------------------------------------------------- inputs
class Inputs:
    """Valid inputs the cases start from, made once."""

    def __init__(self, root: Path, dataset: Path | None) -> None:
        self.root = root
        self.dataset = dataset or self._make_dataset(root / "dataset")
        self.grasps = sorted(p for p in (self.dataset / "contactpose_data").glob("*/*") if p.is_dir())
        self.sequence = root / "valid.npz"
        run([*HPR, "data", "convert", str(self.grasps[0]), "--out", str(self.sequence)], check=True)

    @staticmethod
    def _make_dataset(out: Path) -> Path:
        print("making a two-grasp data set ...", flush=True)
        run([*HPR, "bench", "make", "--objects", "builtin", "--only", "013_apple", "--grasps-per-object", "2",
             "--frames", "25", "--out", str(out), "--quiet"], check=True)  # fmt: skip
        return out

    def copy_dataset(self, to: Path) -> Path:
        shutil.copytree(self.dataset, to)
        return to

    def sequence_with(self, to: Path, header: dict | None = None, arrays: dict | None = None) -> Path:
        """A copy of the valid sequence file with header fields and arrays replaced."""
        with np.load(self.sequence, allow_pickle=False) as data:
            head = json.loads(str(data["header"]))
            arrs = {k: data[k] for k in data.files if k != "header"}
        head.update(header or {})
        arrs.update(arrays or {})
        with open(to, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(head)), **arrs)
        return to


def run(argv: list[str], check: bool = False, env: dict | None = None, timeout: float = TIME_LIMIT):
    full_env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **(env or {})}
    proc = subprocess.run(argv, capture_output=True, text=True, env=full_env, timeout=timeout, cwd=REPO)
    if check and proc.returncode != 0:
        raise SystemExit(f"setup command failed ({proc.returncode}): {' '.join(argv)}\n{proc.stderr[-2000:]}")
    return proc


@contextlib.contextmanager
def mounted(path: Path, options: str):
    """A tmpfs at ``path`` (root only); yields False where mounting is refused."""
    path.mkdir(parents=True, exist_ok=True)
    ok = (
        subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True).returncode == 0
    )
    try:
        yield ok
    finally:
        if ok:
            subprocess.run(["umount", str(path)], capture_output=True)


def listing(folder: Path | None) -> list[str]:
    if folder is None or not folder.exists():
        return []
    if folder.is_file():
        return [folder.name]
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


# ----------------------------------------------------------------------------- cases
def cases(inp: Inputs) -> list[Case]:
    seq = lambda: str(inp.sequence)  # noqa: E731
    ds = lambda: str(inp.dataset)  # noqa: E731
    quick = ["--epochs", "2", "--quiet"]

    def file_at(work: Path) -> Path:
        target = work / "taken"
        target.write_text("a file, not a folder\n")
        return target

    out: list[Case] = []

    # Output paths: a file, a read-only folder, a full disk, for every command that writes.
    for command, argv in (
        ("refine", lambda o: ["refine", seq(), "--out", o, *quick]),
        ("evaluate", lambda o: ["evaluate", ds(), "--out", o, "--epochs", "2", "--quiet"]),
        ("run", lambda o: ["run", ds(), "--out", o, "--epochs", "2", "--no-progress"]),
        ("validate", lambda o: ["validate", seq(), "--out", o]),
        (
            "bench make",
            lambda o: [
                "bench",
                "make",
                "--objects",
                "builtin",
                "--only",
                "013_apple",
                "--frames",
                "25",
                "--out",
                o,
                "--quiet",
            ],
        ),
        ("demo", lambda o: ["demo", "--out", o, "--epochs", "2", "--no-progress"]),
    ):
        out.append(Case(f"out-is-file-{command.replace(' ', '-')}", f"`hpr {command}` --out is a file", 2,
                        lambda w, a=argv: ([*HPR, *a(str(file_at(w)))], w / "taken"),
                        allowed_files=("taken",)))  # fmt: skip
        out.append(Case(f"out-read-only-{command.replace(' ', '-')}", f"`hpr {command}` --out in a read-only folder", 2,
                        lambda w, a=argv: ([*HPR, *a(str(w / "ro" / "out"))], w / "ro"),
                        needs_mount=True))  # fmt: skip
        out.append(Case(f"out-full-disk-{command.replace(' ', '-')}",
                        f"`hpr {command}` --out on a full disk (checked before work)", 2,
                        lambda w, a=argv: ([*HPR, *a(str(w / "full" / "out"))], w / "full"),
                        needs_mount=True))  # fmt: skip
    for command, argv in (
        ("hand export", lambda o: ["hand", "export", "--out", o]),
        ("data convert", lambda o: ["data", "convert", str(inp.grasps[0]), "--out", o]),
    ):

        def folder_as_file(w: Path, a=argv) -> tuple[list[str], Path]:
            (w / "dir.npz").mkdir()
            return [*HPR, *a(str(w / "dir.npz"))], w / "dir.npz"

        out.append(
            Case(f"out-is-folder-{command.replace(' ', '-')}", f"`hpr {command}` --out is a folder", 2, folder_as_file)
        )
        out.append(Case(f"out-read-only-{command.replace(' ', '-')}", f"`hpr {command}` --out in a read-only folder", 2,
                        lambda w, a=argv: ([*HPR, *a(str(w / "ro" / "x.npz"))], w / "ro"),
                        needs_mount=True))  # fmt: skip
    out.append(Case("write-fails-full-disk-refine", "`hpr refine`: the disk fills while the result is written "
                    "(free-space check off)", 2,
                    lambda w: ([*HPR, "refine", seq(), "--out", str(w / "full" / "out"), *quick], w / "full"),
                    needs_mount=True, env={"HPR_MIN_FREE_MB": "0"}))  # fmt: skip

    # Units.
    def mm_sequence(w: Path):
        with np.load(inp.sequence) as d:
            verts = d["object_vertices"] * 1000.0
        return [
            *HPR,
            "refine",
            str(inp.sequence_with(w / "mm.npz", arrays={"object_vertices": verts})),
            "--out",
            str(w / "o"),
            *quick,
        ], w / "o"

    def tiny_sequence(w: Path):
        with np.load(inp.sequence) as d:
            v = d["object_vertices"]
            verts = (v - v.mean(0)) * (0.00075 / np.ptp(v, axis=0).max())
        return [
            *HPR,
            "refine",
            str(inp.sequence_with(w / "tiny.npz", arrays={"object_vertices": verts})),
            "--out",
            str(w / "o"),
            *quick,
        ], w / "o"

    def mm_models(w: Path):
        import trimesh

        src = REPO / "hpr" / "objects" / "data" / "013_apple.ply"
        mesh = trimesh.load(src, process=False)
        mesh.apply_scale(1000.0)
        (w / "objs").mkdir()
        mesh.export(w / "objs" / "013_apple.ply")
        return _bench_make_on_objs(w)

    out += [
        Case("units-mm-sequence", "sequence file whose object mesh is in millimetres", 2, mm_sequence),
        Case("units-tiny-object", "object of 0.75 mm, in metres", 2, tiny_sequence),
        Case("units-mm-bench", "`hpr bench make` on a mesh in millimetres, read as metres", 2, mm_models),
    ]

    # Types and shapes.
    def bad_seq(name: str, header=None, arrays=None):
        return lambda w: (
            [*HPR, "refine", str(inp.sequence_with(w / f"{name}.npz", header, arrays)), "--out", str(w / "o"), *quick],
            w / "o",
        )

    out += [
        Case(
            "type-mass-string", "sequence file: object mass is a string", 2, bad_seq("mass", {"object_mass": "heavy"})
        ),
        Case(
            "type-string-array",
            "sequence file: hand_transl is an array of strings",
            2,
            bad_seq("strarr", arrays={"hand_transl": np.array([["a", "b", "c"]] * 25)}),
        ),  # fmt: skip
        Case(
            "shape-gravity-2",
            "sequence file: gravity of shape (2,)",
            2,
            bad_seq("g2", arrays={"gravity": np.array([0.0, -9.8])}),
        ),
        Case("type-fps-string", "sequence file: fps is a string", 2, bad_seq("fps", {"fps": "thirty"})),
    ]

    def meta_case(name: str, change: dict, command: str):
        def setup(w: Path):
            root = inp.copy_dataset(w / "ds")
            meta_path = root / "hpr_dataset.json"
            meta = json.loads(meta_path.read_text())
            meta.update(change)
            meta_path.write_text(json.dumps(meta))
            if command == "check":
                return [*HPR, "data", "check", str(root)], None
            return [
                *HPR,
                "data",
                "convert",
                str(sorted(root.glob("contactpose_data/*/*"))[0]),
                "--out",
                str(w / "o" / "s.npz"),
            ], w / "o"

        return setup

    for key, value in (("fps", "30"), ("gravity", "down"), ("gravity", [0.0, -9.8])):
        for command in ("check", "convert"):
            expect = 1 if command == "check" else 2
            out.append(Case(f"meta-{key}-{type(value).__name__}-{command}",
                            f"`hpr data {command}`: hpr_dataset.json {key} = {json.dumps(value)}",
                            expect, meta_case(key, {key: value}, command)))  # fmt: skip

    def masses_string(w: Path):
        root = inp.copy_dataset(w / "ds")
        meta_path = root / "hpr_dataset.json"
        meta = json.loads(meta_path.read_text())
        meta["object_masses"] = {k: "heavy" for k in meta["object_masses"]}
        meta_path.write_text(json.dumps(meta))
        return [*HPR, "data", "check", str(root)], None

    def valid_string(w: Path):
        root = inp.copy_dataset(w / "ds")
        ann = sorted(root.glob("contactpose_data/*/*/annotations.json"))[0]
        data = json.loads(ann.read_text())
        for hand in data["hands"]:
            hand["valid"] = "false"
        ann.write_text(json.dumps(data))
        return [*HPR, "data", "check", str(root)], None

    def validate_batch(w: Path):
        (w / "in").mkdir()
        shutil.copy(inp.sequence, w / "in" / "good.npz")
        (w / "in" / "bad.npz").write_bytes(b"not a zip file")
        return [*HPR, "validate", str(w / "in"), "--out", str(w / "o")], w / "o"

    out += [
        Case("meta-mass-string-check", "`hpr data check`: object masses are strings", 1, masses_string),
        Case("annotations-valid-string", '`hpr data check`: "valid": "false" (a string)', 1, valid_string),
        Case(
            "validate-one-bad-file",
            "`hpr validate DIR`: one bad file among good ones (a failed row, the rest done)",
            1,
            validate_batch,
            allowed_files=("validation.csv", "*/per_frame.csv", "*/scene.xml"),
        ),  # fmt: skip
    ]

    # Ranges of config values and options.
    for label, extra in (
        ("weight-negative", ["--set", "weights.penetration=-1"]),
        ("lr-negative", ["--set", "optim.lr_finger=-1"]),
        ("epochs-nan", ["--set", "schedule.epochs=nan"]),
        ("epochs-inf", ["--set", "schedule.epochs=inf"]),
        ("epochs-1e400", ["--set", "schedule.epochs=1e400"]),
        ("physics-1e999", ["--set", "weights.physics=1e999"]),
        ("device-tpu", ["--device", "tpu"]),
        ("epochs-negative", ["--epochs", "-1"]),
    ):
        out.append(Case(f"range-{label}", f"`hpr refine {' '.join(extra)}`", 2,
                        lambda w, e=extra: ([*HPR, "refine", seq(), "--out", str(w / "o"), "--quiet", *e],
                                            w / "o")))  # fmt: skip

    def toml_negative(w: Path):
        (w / "cfg.toml").write_text("[optim]\nlr_hand_rot = -1e-3\n")
        return [*HPR, "refine", seq(), "--out", str(w / "o"), "--config", str(w / "cfg.toml"), "--quiet"], w / "o"

    out += [
        Case(
            "range-toml-names-file", "`hpr refine --config` with a negative learning rate in the TOML", 2, toml_negative
        ),
        Case(
            "range-betas-1e6",
            "`hpr hand export --betas 1e6 ...`",
            2,
            lambda w: (
                [*HPR, "hand", "export", "--betas", "1e6", *["0"] * 9, "--out", str(w / "o" / "h.ply")],
                w / "o",
            ),
        ),  # fmt: skip
        Case(
            "range-evaluate-limit-0",
            "`hpr evaluate --limit 0`",
            2,
            lambda w: ([*HPR, "evaluate", ds(), "--out", str(w / "o"), "--limit", "0"], w / "o"),
        ),
        Case(
            "range-run-limit-0",
            "`hpr run --limit 0`",
            2,
            lambda w: ([*HPR, "run", ds(), "--out", str(w / "o"), "--limit", "0"], w / "o"),
        ),
        Case(
            "range-run-device-tpu",
            "`hpr run --device tpu`",
            2,
            lambda w: ([*HPR, "run", ds(), "--out", str(w / "o"), "--device", "tpu"], w / "o"),
        ),
        Case(
            "range-demo-epochs-negative",
            "`hpr demo --epochs -1`",
            2,
            lambda w: ([*HPR, "demo", "--out", str(w / "o"), "--epochs", "-1"], w / "o"),
        ),
    ]

    # Crafted MANO files (the tests' writer of MANO-structured pickles).
    def crafted_mano(kind: str):
        def setup(w: Path):
            import scipy.sparse

            sys.path.insert(0, str(REPO / "tests"))
            from test_mano_pickle import make_mano_arrays, write_mano_pickle

            arrays = make_mano_arrays()
            path = w / "MANO_RIGHT.pkl"
            if kind == "zero-rows":
                arrays["J_regressor"][3] = 0.0
                arrays["J"] = arrays["J_regressor"] @ arrays["v_template"]
                write_mano_pickle(path, arrays)
            else:
                m = scipy.sparse.csc_matrix(arrays["J_regressor"])
                n = 200_000
                indptr = np.concatenate([m.indptr, np.full(n - m.shape[1], m.indptr[-1])])
                big = scipy.sparse.csc_matrix((m.data, m.indices, indptr), shape=(n, n))
                write_mano_pickle(path, arrays, style="py3-proto2", extra={"J_regressor": big})
            return [*HPR, "hand", "export", "--model", str(path), "--out", str(w / "o" / "h.ply")], w / "o"

        return setup

    out += [
        Case(
            "mano-regressor-zero-rows",
            "MANO pickle whose J_regressor has an all-zero row",
            2,
            crafted_mano("zero-rows"),
        ),
        Case(
            "mano-sparse-200000",
            "MANO pickle with a sparse J_regressor declared 200000 x 200000",
            2,
            crafted_mano("sparse"),
        ),
    ]

    # Sizes, and cheap checks first.
    def big_mesh(w: Path):
        import trimesh

        grid = trimesh.creation.icosphere(subdivisions=8, radius=0.04)  # 1.3 M faces
        big = trimesh.util.concatenate([grid, grid.copy().apply_translation([0.0, 0.0, 0.001])])
        (w / "objs").mkdir()
        big.export(w / "objs" / "big.ply")
        return _bench_make_on_objs(w)

    out += [
        Case("size-2m-faces", "`hpr bench make` on a 2.6-million-face mesh", 2, big_mesh),
        Case(
            "cheap-bench-frames-20",
            "`hpr bench make --frames 20`",
            2,
            lambda w: (
                [
                    *HPR,
                    "bench",
                    "make",
                    "--objects",
                    "builtin",
                    "--only",
                    "013_apple",
                    "--frames",
                    "20",
                    "--out",
                    str(w / "o"),
                ],
                w / "o",
            ),
        ),  # fmt: skip
    ]

    # Exit codes of batches with some failed items.
    def dataset_one_broken(w: Path):
        root = inp.copy_dataset(w / "ds")
        grasp = sorted(root.glob("contactpose_data/*/*"))[1]
        (grasp / "annotations.json").write_text("{ not json")
        return root

    def second_run(w: Path):
        first = subprocess.Popen(
            [*HPR, "run", ds(), "--out", str(w / "o"), "--epochs", "300", "--no-progress"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO,
            env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)},
        )  # fmt: skip
        BACKGROUND.append(first)
        lock = w / "o" / ".hpr.lock"
        for _ in range(600):
            if lock.is_file() and lock.read_text().startswith("pid"):
                break
            time.sleep(0.1)
        return [*HPR, "run", ds(), "--out", str(w / "o"), "--epochs", "300", "--no-progress"], None

    out += [
        Case(
            "exit-evaluate-some-failed",
            "`hpr evaluate`: one grasp of two is broken",
            1,
            lambda w: (
                [*HPR, "evaluate", str(dataset_one_broken(w)), "--out", str(w / "o"), "--epochs", "2", "--quiet"],
                w / "o",
            ),
            allowed_files=("per_sequence.csv", "summary.csv", "histogram.png", ".hpr.lock"),
        ),  # fmt: skip
        Case(
            "exit-run-some-failed",
            "`hpr run`: one grasp of two is broken",
            1,
            lambda w: (
                [*HPR, "run", str(dataset_one_broken(w)), "--out", str(w / "o"), "--epochs", "2", "--no-progress"],
                w / "o",
            ),
            allowed_files=("*",),
        ),  # fmt: skip
        Case(
            "lock-two-runs-one-folder",
            "a second `hpr run` on the folder of one still running",
            2,
            second_run,
            allowed_files=("*",),
        ),  # fmt: skip
        Case(
            "exit-data-check-problems",
            "`hpr data check`: one grasp of two is broken",
            1,
            lambda w: ([*HPR, "data", "check", str(dataset_one_broken(w))], None),
        ),
        Case(
            "exit-data-check-not-a-dataset",
            "`hpr data check` on an empty folder",
            2,
            lambda w: ([*HPR, "data", "check", str(w)], None),
        ),
    ]
    return out


def run_case(case: Case, work: Path) -> Outcome:
    work.mkdir(parents=True)
    with contextlib.ExitStack() as stack:
        if case.needs_mount:
            ro = stack.enter_context(mounted(work / "ro", "size=16m"))
            full = stack.enter_context(mounted(work / "full", "size=256k"))
            if not (ro and full):
                return Outcome(case, "", None, "", False, False, [], 0.0, skipped="mount refused (needs root)")
            subprocess.run(["mount", "-o", "remount,ro", str(work / "ro")], capture_output=True)
            # Fill the small disk but for a few kilobytes.
            with contextlib.suppress(OSError), open(work / "full" / ".filler", "wb") as fh:
                fh.write(b"\0" * (256 * 1024 - 8 * 1024))
        argv, watched = case.setup(work)
        before = set(listing(watched))
        # $W: the case's folder; $IN: the valid inputs made once (both temporary).
        command = "hpr " + " ".join(a.replace(str(work), "$W").replace(str(work.parent), "$IN") for a in argv[3:])
        t0 = time.perf_counter()
        try:
            proc = run(argv, env=case.env)
            code, text, hang = proc.returncode, (proc.stderr.strip() or proc.stdout.strip()), False
        except subprocess.TimeoutExpired as exc:
            code, text, hang = (
                None,
                (exc.stderr or b"").decode(errors="replace")
                if isinstance(exc.stderr, bytes)
                else str(exc.stderr or ""),
                True,
            )
        seconds = time.perf_counter() - t0
        for proc_bg in BACKGROUND:
            proc_bg.kill()
            proc_bg.wait()
        BACKGROUND.clear()
        left = [f for f in listing(watched) if f not in before and f != ".filler"]
    if proc_first := [ln for ln in text.splitlines() if ln.strip()]:
        # The error line if there is one (stderr comes first), else the last summary line.
        errors = [ln for ln in proc_first if ln.startswith("hpr:")] or [ln for ln in proc_first if "FAILED" in ln]
        first = errors[0].strip() if errors else proc_first[-1]
    else:
        first = ""
    return Outcome(
        case,
        command,
        code,
        first.replace(str(work), "$W").replace(str(work.parent), "$IN"),
        "Traceback (most recent call last)" in text,
        hang,
        left,
        seconds,
    )


def write_report(outcomes: list[Outcome], path: Path, seconds: float) -> None:
    lines = [
        "# Bad input: what every case of the bad-input issue does now",
        "",
        f"Made by `python benchmarks/bad_input_report.py` on {time.strftime('%Y-%m-%d')} ({seconds:.0f} s, "
        "2-core CPU). Each case runs the real `hpr` command in a subprocess; `$W` is the case's scratch folder, "
        "`$IN` the folder of valid inputs (a two-grasp data set and a sequence file made from it). "
        "'Files left' lists files the command created in the output location (the lock file of `hpr run` and "
        "`hpr evaluate` aside where the case expects it). OK means: the expected exit code, no traceback, no hang "
        "and no stray file.",
        "",
        "| Case | What | Command | Exit (expected) | First line printed | Files left | OK |",
        "|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        if o.skipped:
            lines.append(f"| {o.case.name} | {o.case.why} | | skipped | {o.skipped} | | - |")
            continue
        line = o.first_line.replace("|", "\\|")
        if len(line) > 220:
            line = line[:217] + "..."
        files = ", ".join(o.files_left) or "none"
        state = "yes" if o.ok else ("NO (traceback)" if o.traceback else "NO (hang)" if o.hang else "NO")
        lines.append(
            f"| {o.case.name} | {o.case.why} | `{o.command}` | {o.exit_code} ({o.case.expect}) "
            f"| {line} | {files} | {state} |"
        )
    bad = [o for o in outcomes if not o.ok]
    lines += [
        "",
        f"{len(outcomes) - len(bad)} of {len(outcomes)} cases OK"
        + (f"; not OK: {', '.join(o.case.name for o in bad)}" if bad else "")
        + ".",
    ]
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--dataset", type=Path, default=None, help="a small valid data set to start from (default: make one)"
    )
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "bad_input.md")
    parser.add_argument("--only", nargs="*", default=None, help="run only cases whose name contains one of these")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hpr-bad-input-") as tmp:
        inp = Inputs(Path(tmp), args.dataset)
        outcomes = []
        for i, case in enumerate(cases(inp)):
            if args.only and not any(k in case.name for k in args.only):
                continue
            o = run_case(case, Path(tmp) / f"case{i:02d}")
            outcomes.append(o)
            print(
                f"{'ok ' if o.ok else 'BAD'} {case.name}: exit {o.exit_code} ({o.seconds:.1f} s) {o.first_line[:150]}",
                flush=True,
            )
    write_report(outcomes, args.out, time.perf_counter() - t0)
    print(f"wrote {args.out}")
    return 0 if all(o.ok for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
