"""``usv-companion`` imports only the module of the sub-command it runs (usv_companion.cli):
the parser it builds must read and parse exactly as the one with every module registered."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from usv_companion.cli import COMMAND_MODULES, COMMANDS, build_parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _helps(parser: argparse.ArgumentParser, prefix: str = "") -> dict[str, str]:
    """Every --help text of a parser tree, by command path."""
    out = {prefix: parser.format_help()}
    for name, child in _subparsers(parser).items():
        out.update(_helps(child, f"{prefix} {name}".strip()))
    return out


def test_the_top_level_help_is_the_same_as_with_every_command_registered() -> None:
    eager = build_parser()
    for argv in ([], ["--help"], ["--version"], ["no-such-command"]):
        assert build_parser(argv).format_help() == eager.format_help()


@pytest.mark.parametrize("name", [name for name, _, _ in COMMANDS])
def test_a_commands_parser_is_the_one_its_module_registers(name: str) -> None:
    eager = _helps(build_parser())
    lazy = _helps(build_parser([name]))
    mine = {path: text for path, text in eager.items() if path.split(" ")[0] == name}
    assert mine and all(lazy[path] == text for path, text in mine.items())
    # the other commands: by name and the same one-line help (the top-level listing)
    assert lazy[""] == eager[""]


def test_the_table_names_the_modules_in_the_order_they_register() -> None:
    eager = _subparsers(build_parser())
    assert list(eager) == [name for name, _, _ in COMMANDS]
    assert tuple(module for _, module, _ in COMMANDS) == COMMAND_MODULES
    for name, module, _ in COMMANDS:
        parsers = [eager[name], *_subparsers(eager[name]).values()]
        funcs = [p.get_default("func") for p in parsers if p.get_default("func") is not None]
        assert funcs and all(f.__module__ == module for f in funcs)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "paper-case2-line", "--duration", "3"],
        ["run", "--connect", "udpin:127.0.0.1:14550", "--mission", "m.yaml"],
        ["mission", "validate", "-q", "a.yaml", "b.yaml"],
        ["replay", "x.tlog", "--mission", "m.yaml", "--compare"],
        ["-h", "run"],
    ],
)
def test_arguments_parse_the_same(argv: list[str]) -> None:
    if "-h" in argv:
        with pytest.raises(SystemExit):
            build_parser(argv).parse_args(argv)
        return
    assert vars(build_parser(argv).parse_args(argv)) == vars(build_parser().parse_args(argv))


def test_version_and_one_command_import_only_that_commands_module() -> None:
    """In a fresh interpreter, so that no other test's imports count."""
    code = (
        "import json, sys\n"
        "from usv_companion.cli import COMMAND_MODULES, build_parser\n"
        "build_parser(['--version'])\n"
        "first = [m for m in COMMAND_MODULES if m in sys.modules]\n"
        "build_parser(['install-service', '--dry-run'])\n"
        "print(json.dumps([first, [m for m in COMMAND_MODULES if m in sys.modules]]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert json.loads(out.stdout) == [[], ["usv_companion.commands.install_service"]]
