"""The ``junction`` command: a dispatcher; each subcommand lives in its own package."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from generate.cli import add_parsers as generate_parsers

    parser = argparse.ArgumentParser(
        prog="junction", description="SUMO co-simulation for RL at unsignalized junctions"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    generate_parsers(sub)
    for name in ("train_parsers", "eval_parsers", "plot_parsers", "replay_parsers"):
        adder = _optional(name)
        if adder is not None:
            adder(sub)
    return parser


def _optional(name: str):
    """Subcommands of the train package (registered once they exist)."""
    import importlib

    module = {"train_parsers": "train.run", "eval_parsers": "train.evaluate", "plot_parsers": "train.plot",
              "replay_parsers": "train.replay_cli"}[name]
    try:
        return importlib.import_module(module).add_parsers
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        return None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
