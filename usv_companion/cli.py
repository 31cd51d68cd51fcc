"""``usv-companion``: the command line. Each sub-command lives in its own module.

A sub-command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (``args -> exit code``) as the parser default.

Only the module of the sub-command being run is imported (each pulls in numpy, the MAVLink
dialect, asyncio, ... : about 0.3 s of CPU for all eight). The others are listed in the parser
by name and one-line help alone, from :data:`COMMANDS`, which is all that ``usv-companion
--help`` and a mistyped command's error show. A test checks that every help text, and the
parsed arguments, are the same as with every module registered.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import UsvError

# The sub-commands in the order --help lists them: name, the module that registers it, and the
# one-line help that its register() gives to add_parser (the same text: tests/test_cli_lazy.py).
COMMANDS: tuple[tuple[str, str, str], ...] = (
    (
        "simulate",
        "usv_companion.commands.simulate",
        "run a mission in process on the 3-DOF plant and report how well it followed",
    ),
    (
        "mission",
        "usv_companion.mission.cli",
        "check, show, plot, convert, upload and download missions",
    ),
    (
        "run",
        "usv_companion.commands.run",
        "follow a mission on a MAVLink link (the companion service)",
    ),
    (
        "demo",
        "usv_companion.commands.demo",
        "run usv-sitl and the daemon on loopback, follow a mission, report and plot",
    ),
    (
        "replay",
        "usv_companion.commands.replay",
        "feed a recorded .tlog through telemetry and the law; compare set-points",
    ),
    (
        "install-service",
        "usv_companion.commands.install_service",
        "install the systemd unit, its system user and an example config",
    ),
    (
        "identify",
        "usv_companion.commands.identify",
        "fit the boat's model (masses, damping, thrust, lag) to a log; write a profile",
    ),
    (
        "tune",
        "usv_companion.commands.tune",
        "choose k1, k2, k3, l1..l4, ki_u, ki_r, ilos_kappa for a vessel profile by Monte "
        "Carlo (Optuna)",
    ),
)

# Modules that provide sub-commands, in the order they are listed in --help.
COMMAND_MODULES: tuple[str, ...] = tuple(module for _, module, _ in COMMANDS)


def _command_named(argv: Sequence[str]) -> str | None:
    """The sub-command an argument list runs: its first argument, when that is a command's
    name (the top-level parser has no option that takes a value, so nothing else can come
    first but ``-h`` or ``--version``, which need no sub-command's module)."""
    names = {name for name, _, _ in COMMANDS}
    for arg in argv:
        if arg.startswith("-"):
            continue
        return arg if arg in names else None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser for ``argv``: every sub-command registered by its module when ``argv`` is
    None, else only the one that ``argv`` runs, the others by name and help (module
    docstring)."""
    parser = argparse.ArgumentParser(
        prog="usv-companion",
        description="Improved-LOS guidance and backstepping control for unmanned surface "
        "vessels (Liu et al. 2017), over MAVLink.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    wanted = None if argv is None else _command_named(argv)
    for name, module, help_text in COMMANDS:
        if argv is None or name == wanted:
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser(argv)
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
