"""The ``hpr`` command: one entry point, one subcommand per task.

Each subcommand lives in :mod:`hpr.commands` as a thin layer over a documented
Python function, so everything the shell can do, Python code can do too.
A module there defines ``register(subparsers)``, which adds its parser(s) and sets
``func`` (called with the parsed namespace) as the parser default.

Exit codes, the same for every command: 0 everything done; 1 some items failed
(each with a failed row or line, and a summary line); 2 bad input or usage, one line
on stderr and nothing run (:class:`hpr.errors.HprError`, or a dependency outside the
supported range, :mod:`hpr.dependencies`); 130 interrupted by Ctrl-C.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hpr.dependencies import check_dependencies
from hpr.errors import HprError, SomeItemsFailed

#: Subcommand modules, in the order ``hpr --help`` lists them.
COMMAND_MODULES = (
    "hpr.commands.demo",
    "hpr.commands.hand",
    "hpr.commands.data",
    "hpr.commands.bench",
    "hpr.commands.refine",
    "hpr.commands.evaluate",
    "hpr.commands.validate",
    "hpr.commands.run",
    "hpr.commands.show",
)


def build_parser() -> argparse.ArgumentParser:
    from hpr import __version__

    parser = argparse.ArgumentParser(
        prog="hpr",
        description="Physically plausible hand-object pose refinement, validated in MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=f"hpr {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        check_dependencies()
        result = args.func(args)
    except SomeItemsFailed as exc:
        print(f"hpr: {exc}", file=sys.stderr)
        return 1
    except HprError as exc:
        print(f"hpr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hpr: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
