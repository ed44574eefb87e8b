"""``hpr demo``: the refine-then-validate run on the built-in sample."""

from __future__ import annotations

import argparse

from hpr.errors import HprError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="run the pipeline on the built-in sample")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    raise HprError(
        "the demo arrives with the pipeline (`hpr run`), which is not built yet; "
        "`make test` runs the test suite meanwhile"
    )
