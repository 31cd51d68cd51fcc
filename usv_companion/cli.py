"""``usv-companion``: the command line. Each sub-command lives in its own module.

A sub-command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (``args -> exit code``) as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import UsvError

# Modules that provide sub-commands, in the order they are listed in --help.
COMMAND_MODULES: tuple[str, ...] = (
    "usv_companion.commands.simulate",
    "usv_companion.mission.cli",
    "usv_companion.commands.run",
    "usv_companion.commands.demo",
    "usv_companion.commands.replay",
    "usv_companion.commands.install_service",
    "usv_companion.commands.identify",
    "usv_companion.commands.tune",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="usv-companion",
        description="Improved-LOS guidance and backstepping control for unmanned surface "
        "vessels (Liu et al. 2017), over MAVLink.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsvError as exc:
        print(f"usv-companion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
