"""The ``junction`` command: a dispatcher; each subcommand lives in its own package.

Errors are handled here, once: a :class:`sumo_net.errors.JunctionError` (bad input the project
recognised: a damaged file, a refused flag value, an output path in the way) prints one line,
``junction CMD: error: MESSAGE``, and exits 2, as argparse does for its usage errors. Any other
exception is a bug and keeps its traceback (exit 1), even a ``ValueError`` hours into a run.
"""

from __future__ import annotations

import argparse
import os
import sys

from sumo_net.errors import EXIT_USAGE, JunctionError

#: Modules whose ``add_parsers`` registers their subcommands, in help order. Each is light to
#: import: torch, SUMO and friends are imported only when a command runs.
SUBCOMMANDS = (
    "generate.cli",
    "train.run",
    "train.evaluate",
    "train.select",
    "train.plot",
    "env.playback.replay_cli",
    "train.reproduce",
)


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(prog="junction", description="SUMO co-simulation for RL at unsignalized junctions")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS:
        importlib.import_module(module).add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except JunctionError as exc:
        print(f"junction {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (``junction info DIR | head``): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python flushes stdout at exit
        return 141  # 128 + SIGPIPE, as a shell reports it


if __name__ == "__main__":
    sys.exit(main())
