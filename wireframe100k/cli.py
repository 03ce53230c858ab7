"""``wireframe100k`` command line.

Each stage package that has commands holds a ``commands.py`` with ``register(subparsers)``; this
module discovers them, so adding a stage adds its commands without touching this file. Command
functions return an exit code. A ``WireframeError`` becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

import wireframe100k
from wireframe100k.errors import WireframeError


def _command_modules():
    for info in sorted(pkgutil.iter_modules(wireframe100k.__path__), key=lambda m: m.name):
        if info.ispkg and importlib.util.find_spec(f"wireframe100k.{info.name}.commands"):
            yield importlib.import_module(f"wireframe100k.{info.name}.commands")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wireframe100k",
        description="Build, inspect and use the Wireframe-100K multi-view curve dataset.")
    parser.add_argument("--version", action="version", version=wireframe100k.__version__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except WireframeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
