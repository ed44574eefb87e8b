"""``python -m hpr.hand.generator --out PATH``: write the built-in hand as ``.npz``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import hpr.hand.generator
from hpr.hand.generator.build import generate_builtin_hand


def main(argv: list[str] | None = None) -> int:
    """Generate the built-in hand and write it to ``--out``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m hpr.hand.generator", description=hpr.hand.generator.__doc__.splitlines()[0]
    )
    parser.add_argument("--out", type=Path, required=True, help="output .npz (e.g. hpr/hand/data/builtin_right.npz)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pose corpus (default 0)")
    args = parser.parse_args(argv)
    model = generate_builtin_hand(seed=args.seed)
    model.save_npz(args.out)
    print(f"wrote {args.out}: {model.num_vertices} vertices, {len(model.f)} faces")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
