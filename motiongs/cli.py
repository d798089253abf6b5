"""The ``motiongs`` command. Each subcommand lives with the code it drives and registers itself here.

A user's mistake (bad file, bad config) ends as one clear line on stderr and exit code 2, with no
traceback; ``MOTIONGS_DEBUG=1`` shows the traceback anyway.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from motiongs.errors import MotionGSError

# subcommand -> module with register(subparsers) that sets ``func`` on its parser
SUBCOMMANDS = {
    "map": "motiongs.slam.commands",
    "track": "motiongs.slam.commands",
    "simulate": "motiongs.sim.command",
    "eval": "motiongs.eval.command",
    "inspect": "motiongs.data.command",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="motiongs", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for module in dict.fromkeys(SUBCOMMANDS.values()):
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
            continue  # subcommand not built yet
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MotionGSError as e:
        if os.environ.get("MOTIONGS_DEBUG"):
            raise
        print(f"motiongs {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"motiongs {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
