"""The ``chainscout`` command line.

Sub-commands live one per module in :mod:`simulation.commands`; each module exposes
``register(subparsers)`` that adds its parser and sets ``func(args) -> int``. Typed project errors
and bad input end as one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from chainscout.core.errors import ChainscoutError

EXIT_BAD_INPUT = 2


class CliError(ChainscoutError):
    """A bad command-line argument; the message is shown as it is."""


def build_parser() -> argparse.ArgumentParser:
    """The ``chainscout`` parser with every sub-command of :mod:`simulation.commands`."""
    from chainscout.simulation import commands

    parser = argparse.ArgumentParser(
        prog="chainscout",
        description="LiDAR robot teams: explore unknown space, deploy a line-of-sight chain, fuse views.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"chainscout.simulation.commands.{info.name}")
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``chainscout`` with ``argv``; returns the exit code (2 on bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:
        # Output piped into e.g. `head`: stop quietly, as other Unix tools do.
        sys.stderr.close()
        return 1
    except (ChainscoutError, ValueError, OSError) as e:
        # OSError: a missing input, or an output path that is a file, unwritable, on a full disk
        print(f"chainscout {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"chainscout {args.command}: interrupted", file=sys.stderr)
        return 130


def _one_line(e: BaseException) -> str:
    msg = str(e) or type(e).__name__
    if isinstance(e, OSError) and e.filename:
        msg = f"{e.filename}: {e.strerror or msg}"
    return " ".join(msg.split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
