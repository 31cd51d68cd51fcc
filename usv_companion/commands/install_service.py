"""``usv-companion install-service``: put the systemd unit, its user and its config in place.

It copies, from the project's ``systemd/`` directory:

* ``usv-companion.service``   -> ``/etc/systemd/system/usv-companion.service`` (ExecStart points at
  the ``usv-companion`` of the venv this command runs from);
* ``usv-companion.sysusers``  -> ``/etc/sysusers.d/usv-companion.conf``;
* ``usv-companion.tmpfiles``  -> ``/etc/tmpfiles.d/usv-companion.conf``;
* ``config.yaml``             -> ``/etc/usv-companion/config.yaml``, only when there is none yet
  (``--force`` replaces it);

* a mission (``--mission FILE`` or the name of a bundled mission) -> the file the config's
  ``mission:`` names (``/etc/usv-companion/mission.yaml`` in the example config), after checking
  it with the mission loader. Without ``--mission``, when that file does not exist, it says so
  and prints the ``systemctl enable --now`` step only as what to run once it is there;

and, when the config's ``connect`` is a serial device, writes a drop-in
``usv-companion.service.d/50-serial-device.conf`` with ``DeviceAllow=`` for that device and an
ordering after its device unit. It never runs systemctl: it prints the commands that finish the
job. ``--root`` installs below another directory (an image, or a test), ``--dry-run`` only tells.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from ..errors import ConfigError

UNIT_NAME = "usv-companion.service"
DEFAULT_EXEC = "/opt/usv-companion/venv/bin/usv-companion"
DROPIN_NAME = "50-serial-device.conf"

# source file in systemd/ -> (destination below the root, mode, overwrite an existing file?)
FILES: tuple[tuple[str, str, int, bool], ...] = (
    ("usv-companion.service", "etc/systemd/system/usv-companion.service", 0o644, True),
    ("usv-companion.sysusers", "etc/sysusers.d/usv-companion.conf", 0o644, True),
    ("usv-companion.tmpfiles", "etc/tmpfiles.d/usv-companion.conf", 0o644, True),
    ("config.yaml", "etc/usv-companion/config.yaml", 0o640, False),
)
CONFIG_DEST = "etc/usv-companion/config.yaml"
DROPIN_DEST = f"etc/systemd/system/{UNIT_NAME}.d/{DROPIN_NAME}"

NEXT_STEPS = (
    "systemd-sysusers /etc/sysusers.d/usv-companion.conf",
    "systemd-tmpfiles --create /etc/tmpfiles.d/usv-companion.conf",
    "systemctl daemon-reload",
    "systemctl enable --now usv-companion",
)


ActionKind = Literal["write", "keep", "remove"]


@dataclass(frozen=True)
class Action:
    """One file to write (with ``content``), keep as it is, or remove."""

    kind: ActionKind
    dest: Path
    content: bytes = b""
    mode: int = 0o644
    note: str = ""


def default_source() -> Path:
    """The project's ``systemd/`` directory next to the package (a clone or editable install)."""
    return Path(__file__).resolve().parents[2] / "systemd"


def default_exec() -> str:
    """The ``usv-companion`` launcher of the running interpreter's environment, if it exists."""
    candidate = Path(sys.prefix) / "bin" / "usv-companion"
    return str(candidate) if candidate.is_file() else DEFAULT_EXEC


def unit_name_from_path(path: str) -> str:
    """systemd's escaping of a path into a unit name, as ``systemd-escape --path`` does.

    '/' becomes '-'; every byte outside ``[A-Za-z0-9:_.]``, and a leading '.', becomes
    ``\\xNN`` (systemd.unit(5), "String escaping for inclusion in unit names").
    """
    parts = [p for p in path.split("/") if p and p != "."]
    if not parts:
        return "-"
    text = "/".join(parts).encode()
    out: list[str] = []
    for i, byte in enumerate(text):
        c = chr(byte)
        if c == "/":
            out.append("-")
        elif (c.isascii() and (c.isalnum() or c in ":_.")) and not (i == 0 and c == "."):
            out.append(c)
        else:
            out.append(f"\\x{byte:02x}")
    return "".join(out)


def serial_device(connect: str) -> str | None:
    """The device path of a serial connection string, or None for a network link.

    Parsed by the daemon's own :func:`~usv_companion.mavlink.link.parse_endpoint`, so both agree:
    ``/dev/ttyACM0,921600`` and ``/dev/ttyAMA0:57600`` name ``/dev/ttyACM0`` and
    ``/dev/ttyAMA0``; ``udpin:...``, ``tcp:...`` are not serial.
    """
    from ..errors import LinkError
    from ..mavlink.link import parse_endpoint

    try:
        endpoint = parse_endpoint(connect)
    except LinkError:
        return None
    return (
        endpoint.device if endpoint.kind == "serial" and endpoint.device.startswith("/") else None
    )


def device_dropin(device: str, connect: str) -> bytes:
    """The drop-in that lets the service open ``device`` and waits for its device unit."""
    unit = unit_name_from_path(device) + ".device"
    return (
        f"# Written by `usv-companion install-service` for connect: {connect}\n"
        "# Opens the device cgroup for this one port and starts the service once it exists.\n"
        "[Unit]\n"
        f"Wants={unit}\n"
        f"After={unit}\n"
        "\n"
        "[Service]\n"
        f"DeviceAllow={device} rw\n"
    ).encode()


def _rewrite_exec(unit_text: str, exec_path: str) -> str:
    if exec_path == DEFAULT_EXEC:
        return unit_text
    if any(c.isspace() for c in exec_path):
        raise ConfigError(f"--exec {exec_path!r}: the path must not contain white space")
    lines = []
    for line in unit_text.splitlines(keepends=True):
        if line.startswith("ExecStart=") and DEFAULT_EXEC in line:
            line = line.replace(DEFAULT_EXEC, exec_path, 1)
        lines.append(line)
    return "".join(lines)


def _read_key(config_path: Path, key: str) -> str | None:
    try:
        data = yaml.safe_load(config_path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(
            f"cannot read {key!r} from the config: {exc}", file=str(config_path)
        ) from exc
    if not isinstance(data, dict):
        return None
    value = data.get(key)
    return value if isinstance(value, str) else None


def _read_connect(config_path: Path) -> str | None:
    return _read_key(config_path, "connect")


def below_root(root: Path, path: str) -> Path:
    """``path`` (absolute, as the service sees it) below the install root."""
    return root / path.lstrip("/")


def missing_mission(root: Path, mission: str | None) -> str | None:
    """What to tell when the config's mission file is not installed (None when all is well)."""
    if mission is None:
        return "the config names no mission: set 'mission:' in it (a file, or 'vehicle')"
    if mission == "vehicle" or below_root(root, mission).is_file():
        return None
    return (
        f"missing: {mission}, the mission the config names; the service cannot start without "
        "it. Install one with `usv-companion install-service --mission FILE` (a mission file "
        "or a bundled mission such as harbour-tour), copy one there (docs/deploy.md, section "
        "4), or set 'mission: vehicle' to use the autopilot's mission"
    )


def mission_action(root: Path, mission_dest: str | None, mission_arg: str) -> Action:
    """Install ``mission_arg`` (checked by the loader) where the config's ``mission:`` points."""
    from ..bundled import resolve_mission
    from ..mission.loader import load_mission

    if mission_dest is None or mission_dest == "vehicle":
        raise ConfigError(
            "--mission: the config's 'mission:' is not a file path (it is "
            f"{mission_dest!r}); set it to e.g. /etc/usv-companion/mission.yaml"
        )
    source = resolve_mission(mission_arg)
    load_mission(source)  # refuse a mission the service would refuse, now
    return Action(
        "write",
        below_root(root, mission_dest),
        Path(source).read_bytes(),
        0o640,
        note=f"from {source}",
    )


def plan_install(
    source: Path,
    root: Path,
    exec_path: str,
    force: bool = False,
    mission: str | None = None,
) -> list[Action]:
    """The files to write or remove for an install below ``root``. Touches nothing.

    ``mission``: a mission file or bundled mission name to install where the config's
    ``mission:`` points.
    """
    if not (source / "usv-companion.service").is_file():
        raise ConfigError(
            f"no usv-companion.service in {source}: pass --source DIR, the systemd/ "
            "directory of a usv-companion checkout"
        )
    actions: list[Action] = []
    for name, dest, mode, overwrite in FILES:
        src = source / name
        target = root / dest
        if target.exists() and not overwrite and not force:
            actions.append(Action("keep", target, note="exists; --force replaces it"))
            continue
        content = src.read_bytes()
        if name == "usv-companion.service":
            content = _rewrite_exec(content.decode(), exec_path).encode()
        actions.append(Action("write", target, content, mode))
    config = root / CONFIG_DEST
    active_config = config if config.exists() and not force else source / "config.yaml"
    connect = _read_connect(active_config)
    if mission is not None:
        actions.append(mission_action(root, _read_key(active_config, "mission"), mission))
    device = serial_device(connect) if connect else None
    dropin = root / DROPIN_DEST
    if device is not None:
        actions.append(Action("write", dropin, device_dropin(device, connect or "")))
    elif dropin.exists():
        actions.append(Action("remove", dropin, note="the link is not serial"))
    return actions


def apply(actions: list[Action], dry_run: bool) -> list[str]:
    """Carry the actions out (unless ``dry_run``); returns one line per action."""
    report: list[str] = []
    verb = "would " if dry_run else ""
    for a in actions:
        if a.kind == "keep":
            report.append(f"{a.dest}: kept ({a.note})")
            continue
        if a.kind == "remove":
            report.append(f"{a.dest}: {verb}remove ({a.note})")
            if not dry_run:
                a.dest.unlink(missing_ok=True)
            continue
        report.append(f"{a.dest}: {verb}write {len(a.content)} bytes, mode {a.mode:04o}")
        if dry_run:
            continue
        a.dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.dest.with_name(a.dest.name + ".tmp")
        tmp.write_bytes(a.content)
        os.chmod(tmp, a.mode)
        os.replace(tmp, a.dest)
    return report


def register(sub: Any) -> None:
    p = sub.add_parser(
        "install-service",
        help="install the systemd unit, its system user and an example config",
        description="Copy the systemd unit, sysusers.d and tmpfiles.d snippets and the example "
        "config into place, and print the commands that enable the service.",
    )
    p.add_argument("--root", default="/", help="install below this directory (default /)")
    p.add_argument("--dry-run", action="store_true", help="only say what would be written")
    p.add_argument(
        "--source",
        type=Path,
        default=None,
        help="the systemd/ directory to copy from (default: the one of this checkout)",
    )
    p.add_argument(
        "--exec",
        dest="exec_path",
        default=None,
        help="the usv-companion executable systemd starts (default: this venv's)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing config.yaml")
    p.add_argument(
        "--mission",
        metavar="FILE|NAME",
        help="mission file (or bundled mission name) to install where the config's 'mission:' "
        "points; replaces the one there",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    root = Path(args.root)
    exec_path = args.exec_path or default_exec()
    if not os.path.isabs(exec_path):
        raise ConfigError(f"--exec {exec_path!r}: systemd needs an absolute path")
    if exec_path.startswith(("/home/", "/root/", "/run/user/")):
        print(
            f"usv-companion: warning: {exec_path} is under a home directory, which the unit's "
            "ProtectHome=yes hides; install the venv under /opt (docs/deploy.md)",
            file=sys.stderr,
        )
    source = args.source or default_source()
    actions = plan_install(source, root, exec_path, args.force, args.mission)
    for line in apply(actions, args.dry_run):
        print(line)
    config = root / CONFIG_DEST
    active_config = config if config.exists() else source / "config.yaml"
    mission = _read_key(active_config, "mission")
    planned = {a.dest for a in actions if a.kind == "write"}
    installing = mission not in (None, "vehicle") and below_root(root, str(mission)) in planned
    missing = None if installing else missing_mission(root, mission)
    if missing is not None:
        print(f"usv-companion: {missing}", file=sys.stderr)
    if root == Path("/"):
        print("then, as root:")
        for step in NEXT_STEPS:
            if missing is not None and step.startswith("systemctl enable"):
                print(f"  {step}    # only once the mission is in place (see above)")
            else:
                print(f"  {step}")
    return 0
