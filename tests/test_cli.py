"""``hpr``'s one exit-code rule: 0 done, 1 some items failed, 2 bad input (one line, nothing run).

Each bad-input case here must stop before any expensive work, so each takes well
under a second of hpr's own time; the full table of cases, through real
subprocesses, is ``benchmarks/bad_input_report.py``.
"""

from __future__ import annotations

import re
import time

import pytest

from hpr.cli import main


def _one_line_error(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    assert err[0].startswith("hpr: error: ")
    return err[0]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["demo", "--epochs", "-1"], r"config key 'epochs' must be in \[0, 1000000\], not -1"),
        (["demo", "--frames", "10"], "frames must be at least 25"),
        (
            ["bench", "make", "--objects", "builtin", "--only", "013_apple", "--frames", "20"],
            "frames must be at least 25",
        ),
        (["hand", "export", "--betas", "1e6", "0", "0", "0", "0", "0", "0", "0", "0", "0"], "betas: 1e"),
        (["run", "{tmp}", "--limit", "0"], "--limit must be at least 1"),
        (["data", "check", "{tmp}"], "no grasp folders"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_quick(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if argv[0] in ("demo", "bench", "run"):
        argv += ["--out", str(out)]
    elif argv[0] == "hand":
        argv += ["--out", str(out / "h.ply")]
    t0 = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t0 < 20.0  # no sample, synthesis or refinement was started
    assert re.search(words, _one_line_error(capsys))
    assert not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--out", "{file}"],
        ["bench", "make", "--objects", "builtin", "--only", "013_apple", "--out", "{file}"],
        ["run", "{tmp}", "--out", "{file}"],
        ["validate", "{tmp}", "--out", "{file}"],
        ["refine", "{tmp}/missing.npz", "--out", "{file}"],
    ],
)
def test_an_output_folder_that_is_a_file_is_refused_first(tmp_path, capsys, argv):
    taken = tmp_path / "taken"
    taken.write_text("mine")
    argv = [a.replace("{file}", str(taken)).replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    line = _one_line_error(capsys)
    assert "taken" in line and ("is not a folder" in line or "does not exist" in line)
    assert taken.read_text() == "mine"


def test_an_output_file_that_is_a_folder_is_refused(tmp_path, capsys):
    (tmp_path / "mesh.ply").mkdir()
    assert main(["hand", "export", "--out", str(tmp_path / "mesh.ply")]) == 2
    assert "is a folder" in _one_line_error(capsys)


def test_some_items_failed_is_exit_1(monkeypatch, capsys):
    import argparse

    from hpr.errors import SomeItemsFailed

    def fails(args: argparse.Namespace) -> int:
        raise SomeItemsFailed("benchmark incomplete: apple 1 of 2")

    # register() reads _run when main() builds the parser, so the patch takes effect.
    monkeypatch.setattr("hpr.commands.show._run", fails)
    assert main(["show", "anything"]) == 1
    assert capsys.readouterr().err.strip() == "hpr: benchmark incomplete: apple 1 of 2"


def test_the_parsers_names_agree_with_the_modules_they_stand_for():
    from hpr.commands.data import FORMATS
    from hpr.data.loading import DATA_FORMATS

    assert FORMATS == DATA_FORMATS


def test_every_command_lets_an_explicit_option_win_over_set(monkeypatch, tmp_path):
    """One precedence rule (hpr.config.load_config): preset, --config, --set, then the options."""
    from hpr.cli import build_parser
    from hpr.commands.refine import build_config

    args = build_parser().parse_args(
        ["refine", "x.npz", "--out", str(tmp_path / "r"), "--set", "schedule.epochs=7", "--epochs", "3"]
    )
    assert build_config(args).schedule.epochs == 3

    seen = {}

    def run_dataset(dataset, out, config):
        seen["run"] = config
        raise SystemExit(0)

    monkeypatch.setattr("hpr.pipeline.runner.run_dataset", run_dataset)
    with pytest.raises(SystemExit):
        main(
            [
                "run",
                str(tmp_path),
                "--out",
                str(tmp_path / "o"),
                "--set",
                "seed=7",
                "--seed",
                "3",
                "--set",
                "refine.schedule.epochs=9",
                "--epochs",
                "2",
            ]
        )
    assert seen["run"].seed == 3 and seen["run"].refine.schedule.epochs == 2

    def load_objects(*a, **k):
        raise SystemExit(0)

    monkeypatch.setattr("hpr.objects.folder.load_objects", load_objects)
    import hpr.config

    original = hpr.config.load_config

    def capture(cls, *a, **k):
        seen["bench"] = cfg = original(cls, *a, **k)
        return cfg

    monkeypatch.setattr("hpr.config.load_config", capture)
    with pytest.raises(SystemExit):
        main(
            [
                "bench",
                "make",
                "--objects",
                "builtin",
                "--out",
                str(tmp_path / "b"),
                "--set",
                "frames=40",
                "--frames",
                "30",
            ]
        )
    assert seen["bench"].frames == 30
