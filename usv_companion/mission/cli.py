"""``usv-companion mission validate|show|plot|convert|upload|download``.

* ``validate FILE...``: one ``FILE:LINE:COL: message`` line per problem and exit 1, or exit 0
  (``FILE: ok ...`` per file unless ``-q``). Never a traceback.
* ``show FILE``: legs, total length, estimated duration at the mission speeds, bounding box.
* ``plot FILE --out FILE.png``: the path with its legs labelled and direction arrows
  (matplotlib, imported only here).
* ``convert IN OUT``: between our YAML, QGC ``.plan`` and QGC WPL 110 (``.waypoints``/``.txt``),
  by file extension.
* ``upload FILE --connect URL``: the mission protocol with progress, failures by name; the
  mission is then read back and compared item by item (``--no-verify`` skips that).
* ``download --connect URL --out FILE.yaml`` (or ``.plan``/``.waypoints``).

``upload`` and ``download`` speak over the daemon's own asyncio link
(:mod:`.exchange`): the connection string means what it means to ``run``, and
``--signing-key FILE`` or ``--config FILE`` (its ``signing:`` section) sign as the daemon does.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Awaitable, Callable
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, LinkError, MissionError, ProtocolError, UsvError
from ..vessel_io import vessel_name_for
from .formats import check_any_mission, peek
from .loader import check_mission, load_mission
from .model import Mission

if TYPE_CHECKING:
    from .exchange import MissionExchange
    from .protocol import Transfer

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_FAILED = 2


def register(sub: Any) -> None:
    p = sub.add_parser(
        "mission",
        help="check, show, plot, convert, upload and download missions",
        description="Mission files (usv_mission: 1, see docs/missions.md): validation, "
        "QGC formats, and the MAVLink mission protocol.",
    )
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)

    v = msub.add_parser("validate", help="check mission files; FILE:LINE:COL: message per error")
    v.add_argument("files", nargs="+", metavar="FILE")
    v.add_argument("-q", "--quiet", action="store_true", help="print nothing for valid files")
    v.set_defaults(func=cmd_validate)

    s = msub.add_parser("show", help="legs, length, duration and bounding box of a mission")
    s.add_argument("file", metavar="FILE")
    s.set_defaults(func=cmd_show)

    pl = msub.add_parser("plot", help="draw the path with its legs labelled (PNG)")
    pl.add_argument("file", metavar="FILE")
    pl.add_argument("--out", required=True, metavar="FILE.png")
    pl.set_defaults(func=cmd_plot)

    c = msub.add_parser("convert", help="between mission YAML, QGC .plan and QGC WPL 110")
    c.add_argument("input", metavar="IN")
    c.add_argument("output", metavar="OUT")
    _conversion_args(c)
    c.set_defaults(func=cmd_convert)

    u = msub.add_parser("upload", help="upload a mission to the vehicle over MAVLink")
    u.add_argument("file", metavar="FILE", help="mission YAML, .plan or WPL file")
    _link_args(u)
    u.add_argument(
        "--tolerance",
        type=float,
        default=0.5,
        metavar="M",
        help="cross-track tolerance for sampling arcs and curves into waypoints (default 0.5 m)",
    )
    u.add_argument(
        "--no-verify",
        dest="verify",
        action="store_false",
        help="do not read the mission back to check that the vehicle holds what was sent",
    )
    u.add_argument("-v", "--verbose", action="store_true", help="print every protocol message")
    u.set_defaults(func=cmd_upload)

    d = msub.add_parser("download", help="download the vehicle's mission into our schema")
    _link_args(d)
    d.add_argument("--out", required=True, metavar="FILE", help=".yaml, .plan or .waypoints")
    _conversion_args(d)
    d.add_argument("-v", "--verbose", action="store_true", help="print every protocol message")
    d.set_defaults(func=cmd_download)


def _link_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        metavar="URL",
        help="as for run: udpin:HOST:PORT (or HOST:PORT), udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT, /dev/DEVICE,BAUD or /dev/DEVICE:BAUD (default: connect: in --config)",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, hex or base64): sign, and drop unsigned input",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="the service's config file: its signing section (and connect) are used",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="seconds to wait for each answer before resending (default 1)",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=8,
        help="resends without progress before giving up (default 8)",
    )
    p.add_argument(
        "--heartbeat-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait for the vehicle's HEARTBEAT (default 5)",
    )


def _conversion_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        metavar="M_S",
        help="default speed when the items set none (default 1.5 m/s)",
    )
    p.add_argument(
        "--smoothing",
        type=float,
        default=None,
        metavar="F",
        help="round waypoint corners (0-1] when making YAML from items",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.5,
        metavar="M",
        help="cross-track tolerance when making items from YAML (default 0.5 m)",
    )
    p.add_argument(
        "--template",
        metavar="FILE.yaml",
        help="take vessel, guidance and control gains from this mission",
    )


def _out(text: str = "") -> None:
    # one write per line: print() writes the text and the newline apart, and a reader merging
    # stdout and stderr could put a note between them ("...in the missionnote: item 4")
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def _err(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def _notes(notes: list[str]) -> None:
    for n in notes:
        _err(f"note: {n}")


# --------------------------------------------------------------------------- validate


def cmd_validate(args: argparse.Namespace) -> int:
    bad = False
    for f in args.files:
        result = check_any_mission(f)
        if result.errors:
            bad = True
            for e in result.errors:
                _out(e.format() if e.file is not None else f"{f}: {e.message}")
        elif not args.quiet:
            m = result.mission
            assert m is not None
            _out(f"{f}: ok ({_plural(len(m.legs), 'leg')}, {m.path.length:.1f} m)")
            _notes(result.notes)
    return EXIT_INVALID if bad else EXIT_OK


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _load_or_report(file: str) -> Mission | None:
    """The mission of a YAML, .plan or WPL file (its notes on stderr), or None (errors out)."""
    result = check_any_mission(file)
    if result.errors:
        for e in result.errors:
            _out(e.format())
        return None
    _notes(result.notes)
    return result.mission


# --------------------------------------------------------------------------- show


def _m(v: float) -> str:
    """A coordinate in metres to 0.1 m, never "-0.0"."""
    text = f"{float(v):.1f}"
    return "0.0" if text == "-0.0" else text


def leg_table(m: Mission, source_lines: bool = True) -> list[str]:
    """The legs as an aligned table: number, kind, label, length, speed, duration, start and
    end (north, east m), and the source line (``source_lines``: the file is the YAML read)."""
    rows = []
    for i, leg in enumerate(m.legs, start=1):
        a, b = m.path.eval(leg.s_start), m.path.eval(leg.s_end)
        rows.append(
            (
                str(i),
                leg.kind,
                repr(leg.label) if leg.label else "",
                f"{leg.length:.1f} m",
                f"{leg.speed:.2f} m/s",
                _duration(leg.length / leg.speed),
                f"({_m(a.x)}, {_m(a.y)})",
                "->",
                f"({_m(b.x)}, {_m(b.y)})",
                f"line {leg.line}" if leg.line and source_lines else "",
            )
        )
    head = ("#", "kind", "label", "length", "speed", "duration", "from", "", "to (north, east m)")
    head = (*head, "")
    width = [max(len(r[k]) for r in (head, *rows)) for k in range(len(head))]
    right = (0, 3, 4, 5)  # numbers right-aligned

    def line(r: tuple[str, ...]) -> str:
        cells = [c.rjust(width[k]) if k in right else c.ljust(width[k]) for k, c in enumerate(r)]
        return ("    " + "  ".join(cells)).rstrip()

    return [line(head), *(line(r) for r in rows)]


def file_kind_of(file: str) -> str:
    """'yaml', 'plan' or 'wpl' (by name, then content); 'yaml' when it cannot tell."""
    from .qgc import file_kind

    try:
        return file_kind(file, peek(file))
    except MissionError:
        return "yaml"


def _duration(seconds: float) -> str:
    s = round(seconds)
    if s < 60:
        return f"{seconds:.1f} s"
    h, rem = divmod(s, 3600)
    mnt, sec = divmod(rem, 60)
    return f"{h}:{mnt:02d}:{sec:02d}" if h else f"{mnt}:{sec:02d}"


def cmd_show(args: argparse.Namespace) -> int:
    m = _load_or_report(args.file)
    if m is None:
        return EXIT_INVALID
    total = m.path.length
    duration = sum(leg.length / leg.speed for leg in m.legs)
    pts = m.path.sample()
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    vessel, warning = vessel_name_for(None, m.vessel)
    _out(f"mission {m.name} ({m.frame} frame, vessel {vessel})")
    if warning is not None:
        _err(f"warning: {warning}")
    _out(
        f"  guidance {m.guidance.name}, gains k1={m.gains.k1:g} k2={m.gains.k2:g} "
        f"k3={m.gains.k3:g}, end: {m.end}"
    )
    _out(f"  {_plural(len(m.legs), 'leg')}:")
    yaml_file = file_kind_of(args.file) == "yaml"
    for line in leg_table(m, source_lines=yaml_file):
        _out(line)
    _out(
        f"  total length {total:.1f} m, estimated duration {_duration(duration)} at the "
        f"mission speeds{' (one lap)' if m.end == 'loop' else ''}"
    )
    _out(
        f"  bounding box: north {_m(lo[0])} .. {_m(hi[0])} m, east {_m(lo[1])} .. {_m(hi[1])} m "
        f"({_m(hi[0] - lo[0])} x {_m(hi[1] - lo[1])} m)"
    )
    if m.origin is not None:
        from .geodesy import LocalFrame

        frame = LocalFrame(*m.origin)
        la0, lo0 = frame.to_global(lo[0], lo[1])
        la1, lo1 = frame.to_global(hi[0], hi[1])
        _out(
            f"  origin {m.origin[0]:.7f}, {m.origin[1]:.7f}; box lat {la0:.7f} .. {la1:.7f}, "
            f"lon {lo0:.7f} .. {lo1:.7f}"
        )
    if m.initial is not None:
        st = m.initial
        _out(
            f"  start state x={_m(st.x)} y={_m(st.y)} m, psi={math.degrees(st.psi) + 0.0:g} deg, "
            f"u={st.u + 0.0:g} m/s; "
            f"s0={'projection' if m.s0 is None else f'{m.s0:g} m'}"
        )
    return EXIT_OK


# --------------------------------------------------------------------------- plot


def plot_mission(m: Mission, out_png: str | FsPath) -> None:
    """The path, legs labelled at their midpoints, arrows along the direction of travel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 9), constrained_layout=True)
    try:
        for i, leg in enumerate(m.legs, start=1):
            n = max(2, int(leg.length / 0.5) + 1)
            s = np.linspace(leg.s_start, leg.s_end, min(n, 20_000))
            g = m.path.eval(s)
            style = ":" if leg.kind == "join" else "-"
            (line,) = ax.plot(g.y, g.x, style, lw=1.8, label=f"{i} {leg.kind}")
            mid = m.path.eval(0.5 * (leg.s_start + leg.s_end))
            text = f"{i} {leg.label or leg.kind}"
            ax.annotate(
                text,
                (float(mid.y), float(mid.x)),
                textcoords="offset points",
                xytext=(6, 6),
                fontsize=8,
                color=line.get_color(),
            )
            for frac in (0.25, 0.75) if leg.length > 1.0 else ():
                sa = leg.s_start + frac * leg.length
                ga = m.path.eval(sa)
                d = max(0.02 * m.path.length, 0.5)
                d = min(d, 0.2 * leg.length)
                ax.annotate(
                    "",
                    xy=(float(ga.y) + d * math.sin(ga.phi), float(ga.x) + d * math.cos(ga.phi)),
                    xytext=(float(ga.y), float(ga.x)),
                    arrowprops={"arrowstyle": "->", "color": line.get_color(), "lw": 1.5},
                )
        g0 = m.path.eval(0.0)
        ax.plot([float(g0.y)], [float(g0.x)], "o", color="k", label="start")
        if m.initial is not None:
            ax.plot([m.initial.y], [m.initial.x], "^", color="C3", label="boat start")
        ax.set_xlabel("east y (m)")
        ax.set_ylabel("north x (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{m.name}: {m.path.length:.0f} m, {_plural(len(m.legs), 'leg')}, end {m.end}")
        fig.savefig(out_png, dpi=110)
    finally:
        plt.close(fig)


def cmd_plot(args: argparse.Namespace) -> int:
    m = _load_or_report(args.file)
    if m is None:
        return EXIT_INVALID
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        _err(
            "usv-companion: error: mission plot needs matplotlib (pip install "
            "'usv-companion[plot]')"
        )
        return EXIT_FAILED
    try:
        plot_mission(m, args.out)
    except OSError as exc:
        _err(f"usv-companion: error: cannot write {args.out}: {exc.strerror or exc}")
        return EXIT_FAILED
    _out(f"wrote {args.out}")
    return EXIT_OK


# --------------------------------------------------------------------------- convert


def _write_items(
    items: list[Any], out: str, name: str, args: argparse.Namespace, vessel: str | None = None
) -> list[str]:
    """Write items as YAML, .plan or WPL (by extension); returns notes. Raises MissionError.

    ``vessel`` (the source mission's) goes into a YAML or .plan; WPL has no place for it.
    """
    from .items import DEFAULT_SPEED_M_S, document_to_yaml, items_to_document
    from .loader import check_mission_text
    from .qgc import file_kind, write_plan, write_wpl

    kind = file_kind(out)
    if kind == "plan":
        text = write_plan(items, vessel=vessel)
        notes: list[str] = []
    elif kind == "wpl":
        text = write_wpl(items)
        notes = [f"WPL has no place for the vessel ({vessel}); it is not kept"] if vessel else []
    else:
        template = load_mission(args.template) if args.template else None
        doc = items_to_document(
            items,
            name=name,
            default_speed=args.speed if args.speed is not None else DEFAULT_SPEED_M_S,
            smoothing=args.smoothing,
            template=template,
            vessel=vessel,
        )
        text = document_to_yaml(doc, header=f"{name}: made by usv-companion from MAVLink items")
        check = check_mission_text(text, out)
        if check.errors:
            raise MissionError(
                "the converted mission does not validate: " + check.errors[0].message, file=out
            )
        notes = doc.notes
    try:
        FsPath(out).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"cannot write: {exc.strerror or exc}", file=out) from None
    return notes


def cmd_convert(args: argparse.Namespace) -> int:
    from .qgc import file_kind, plan_vessel

    try:
        in_kind = file_kind(args.input, peek(args.input))
        out_kind = file_kind(args.output)
        if in_kind == "yaml":
            result = check_mission(args.input)
            if result.errors:
                for e in result.errors:
                    _out(e.format())
                return EXIT_INVALID
            m = result.mission
            assert m is not None
            if out_kind == "yaml":
                _err("usv-companion: error: both files are YAML; convert to .plan or .waypoints")
                return EXIT_FAILED
            from .items import mission_to_items

            plan = mission_to_items(m, args.tolerance)
            items, name, notes, vessel = plan.items, m.name, plan.notes, m.vessel
        else:
            from ..yamlsrc import read_file
            from .qgc import read_items

            items, name, notes = read_items(args.input), FsPath(args.input).stem, []
            vessel = plan_vessel(read_file(args.input, MissionError)) if in_kind == "plan" else None
        notes += _write_items(items, args.output, name, args, vessel)
    except MissionError as exc:
        _out(exc.format())
        return EXIT_INVALID
    _notes(notes)
    _out(f"wrote {args.output} ({len(items)} items, home included)")
    return EXIT_OK


# --------------------------------------------------------------------------- upload / download


def cmd_upload(args: argparse.Namespace) -> int:
    from .items import mission_to_items
    from .qgc import file_kind, read_items

    try:
        kind = file_kind(args.file, peek(args.file))
        if kind == "yaml":
            result = check_mission(args.file)
            if result.errors:
                for e in result.errors:
                    _out(e.format())
                return EXIT_INVALID
            m = result.mission
            assert m is not None
            plan = mission_to_items(m, args.tolerance)
            items = plan.items
            _out(f"mission {m.name}: {plan.summary()}; curves sampled within {args.tolerance:g} m")
            _notes(plan.notes)
        else:
            items = read_items(args.file)
            _out(f"{args.file}: {len(items)} items")
    except MissionError as exc:
        _out(exc.format())
        return EXIT_INVALID
    verify = getattr(args, "verify", True)
    got = _exchange(args, "upload", lambda ex: ex.upload(items, verify))
    if got is None:
        return EXIT_FAILED
    checked = (
        f", verified (read back in {got.verify_seconds:.2f} s)"
        if got.verified
        else ", not verified (--no-verify)"
    )
    _out(
        f"uploaded {len(items)} items in {got.seconds:.2f} s ({got.resends} resends): "
        f"MAV_MISSION_ACCEPTED{checked}"
    )
    return EXIT_OK


def link_settings(args: argparse.Namespace) -> tuple[str, Any]:
    """(connection string, SigningSettings or None) from ``--connect``, ``--signing-key`` and
    ``--config``: the command line wins; the config lends ``connect`` and its ``signing``
    section (with ``--signing-key``, its timestamp file and link id). Raises ConfigError."""
    from ..config import SigningSettings, load_config_file

    file_values = load_config_file(args.config) if args.config else {}
    url = args.connect or file_values.get("connect")
    if not url:
        raise ConfigError(
            "--connect is required (on the command line or as 'connect:' in --config)"
        )
    signing = file_values.get("signing")
    if args.signing_key:
        signing = SigningSettings(
            args.signing_key,
            signing.timestamp_file if signing is not None else None,
            signing.link_id if signing is not None else 0,
        )
    return str(url), signing


def _exchange(
    args: argparse.Namespace, verb: str, run: Callable[[MissionExchange], Awaitable[Any]]
) -> Transfer | None:
    """Connect to the vehicle (:func:`link_settings`), run one mission exchange, always close;
    None on failure (the reason printed as ``usv-companion: VERB failed: ...``)."""
    from .exchange import LinkOptions, VehicleLink, transfer
    from .protocol import stderr_progress

    url, signing = link_settings(args)

    def on_vehicle(v: VehicleLink) -> None:
        signed = ", signed" if signing is not None else ""
        _out(f"vehicle: system {v.system}, component {v.component} on {url}{signed}")

    opts = LinkOptions(
        signing=signing,
        heartbeat_timeout_s=args.heartbeat_timeout,
        timeout_s=args.timeout,
        retries=args.retries,
        progress=stderr_progress(verb),
        log=_out if args.verbose else None,
        on_vehicle=on_vehicle,
    )
    try:
        return transfer(url, run, opts)
    except (LinkError, ProtocolError) as exc:
        _err(f"usv-companion: {verb} failed: {exc}")
        return None


def cmd_download(args: argparse.Namespace) -> int:
    got = _exchange(args, "download", lambda ex: ex.download())
    if got is None:
        return EXIT_FAILED
    _out(f"downloaded {len(got.items)} items in {got.seconds:.2f} s ({got.resends} resends)")
    try:
        notes = _write_items(got.items, args.out, FsPath(args.out).stem, args)
    except MissionError as exc:
        _out(exc.format())
        return EXIT_INVALID
    _notes(notes)
    _out(f"wrote {args.out}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """``python -m usv_companion.mission.cli ...`` (the same as ``usv-companion mission``)."""
    parser = argparse.ArgumentParser(prog="usv-companion")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["mission", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args))
    except UsvError as exc:
        _err(f"usv-companion: error: {exc}")
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
