"""``usv-companion run``: the companion service on a real MAVLink link.

    usv-companion run --connect URL --mission FILE|vehicle [--vessel NAME|FILE] [--config FILE]
                      [--rate HZ] [--output manual-rc|manual-control|guided-rate]
                      [--sysid N] [--log DIR/|FILE.csv] [--auto-engage] [--telemetry-timeout S]
                      [--tlog FILE.tlog | --no-tlog] [--shadow LAW]

Settings come from the defaults, then ``--config``, then the command line
(:mod:`usv_companion.config`). Logging goes to stderr, one event per line, through a queue and
a thread so that a slow terminal or journal never stalls the control loop. Under systemd
(``$NOTIFY_SOCKET``) the service reports READY, STATUS, WATCHDOG and STOPPING
(:mod:`usv_companion.sdnotify`); with a ``signing:`` section it signs what it sends and drops
unsigned traffic (:mod:`usv_companion.mavlink.signing`). Every frame both ways goes to a
``.tlog`` (:mod:`usv_companion.tlog`) unless ``--no-tlog``.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import gc
import logging
import logging.handlers
import os
import queue
import sys
from typing import Any

from ..clock import precise_event_loop
from ..config import RunSettings, load_config_file, merge_settings
from ..daemon import Daemon, DaemonHooks, State, format_report
from ..errors import UsvError
from ..logfiles import default_log_dir, per_run_path, rotate
from ..mavlink.setpoints import OUTPUT_MODES
from ..mission.formats import load_any_mission
from ..mission.model import Mission
from ..tlog import TLOG_KEEP, TLOG_PREFIX
from ..vessel import mission_fit
from ..vessel_io import load_vessel, vessel_name_for

LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
LOG_FORMAT_VERBOSE = "%(relativeCreated)9.1f %(levelname)s %(name)s: %(message)s"


def register(sub: Any) -> None:
    p = sub.add_parser(
        "run",
        help="follow a mission on a MAVLink link (the companion service)",
        description="Follow a mission with the improved-LOS backstepping controller, sending "
        "set-points to an ArduPilot boat over MAVLink. Settings: defaults < --config < options.",
    )
    p.add_argument("--connect", metavar="URL", help="udpin:/udpout:/tcp:HOST:PORT or DEV,BAUD")
    p.add_argument(
        "--mission",
        metavar="FILE|vehicle",
        help="mission YAML, QGC .plan or WPL file, or 'vehicle' (the autopilot's own)",
    )
    p.add_argument("--vessel", metavar="NAME|FILE", help="vessel profile (default: mission's)")
    p.add_argument("--config", metavar="FILE", help="YAML file with these settings")
    p.add_argument("--rate", type=float, metavar="HZ", help="control loop rate (default 50)")
    p.add_argument("--output", choices=OUTPUT_MODES, help="set-point type (default manual-rc)")
    p.add_argument("--sysid", type=int, metavar="N", help="our MAVLink sysid (default 255)")
    p.add_argument(
        "--log",
        metavar="DIR/|FILE.csv",
        help="CSV run log, one file per run named by its UTC start time: DIR/run-<time>.csv, "
        "FILE-<time>.csv (FILE.csv then links to the newest), or a strftime pattern",
    )
    p.add_argument(
        "--log-keep", type=int, metavar="N", help="run logs kept, this run's included (20)"
    )
    p.add_argument(
        "--log-max-mb", type=float, metavar="MB", help="run logs kept in total (1000 MB)"
    )
    p.add_argument(
        "--auto-engage",
        action="store_const",
        const=True,
        help="ask the vehicle for the output's mode and for arming",
    )
    p.add_argument(
        "--telemetry-timeout",
        type=float,
        metavar="S",
        help="older telemetry gives a neutral set-point (default 0.5 s)",
    )
    p.add_argument(
        "--link-timeout", type=float, metavar="S", help="no message for S: stop sending (3 s)"
    )
    p.add_argument(
        "--telemetry-rate", type=float, metavar="HZ", help="stream rate to ask for (= --rate)"
    )
    p.add_argument("--target-sysid", type=int, metavar="N", help="the vehicle's sysid")
    p.add_argument("--report-json", metavar="FILE", help="write the exit report as JSON")
    p.add_argument(
        "--predict",
        dest="predict",
        action="store_const",
        const=True,
        help="predict the state to the control instant (the default)",
    )
    p.add_argument(
        "--no-predict",
        dest="predict",
        action="store_const",
        const=False,
        help="use the last sample as is (no prediction to the control instant)",
    )
    p.add_argument(
        "--current-observer",
        action="store_const",
        const=True,
        help="estimate the ocean current from telemetry and the thrust sent, and give the law "
        "the estimate (manual-rc, manual-control)",
    )
    p.add_argument(
        "--tlog",
        metavar="FILE.tlog",
        help="telemetry log of every MAVLink frame both ways (default: usv-START.tlog beside "
        "--log, else in $XDG_STATE_HOME/usv-companion; the newest 20 kept)",
    )
    p.add_argument(
        "--no-tlog",
        dest="record_tlog",
        action="store_const",
        const=False,
        help="write no .tlog",
    )
    p.add_argument(
        "--shadow",
        metavar="LAW",
        help="also compute this guidance law's commands on the live telemetry and log them "
        "(shadow_* columns of --log), never sending them",
    )
    p.add_argument("-v", "--verbose", action="store_const", const=True, help="debug logging")
    p.set_defaults(func=run)


def settings_from_args(args: argparse.Namespace) -> RunSettings:
    """Merge defaults, the --config file and the options given."""
    file_values = load_config_file(args.config) if args.config else {}
    cli = {
        key: getattr(args, key, None)
        for key in (
            "connect",
            "mission",
            "vessel",
            "rate",
            "output",
            "sysid",
            "log",
            "log_keep",
            "log_max_mb",
            "auto_engage",
            "telemetry_timeout",
            "link_timeout",
            "telemetry_rate",
            "target_sysid",
            "report_json",
            "predict",
            "current_observer",
            "verbose",
            "tlog",
            "record_tlog",
            "shadow",
        )
    }
    return merge_settings(file_values, cli)


def load_run_mission(settings: RunSettings) -> Mission:
    """The mission file, or with ``vehicle`` the autopilot's own mission.

    ``run`` itself passes no mission for ``vehicle``: the service downloads it over its own link
    (:mod:`usv_companion.daemon.session`). Here, for other callers, ``vehicle`` opens the
    connection string, downloads, and closes it again. Either way it is validated by the
    mission loader like a file.
    """
    if settings.mission != "vehicle":
        # YAML, .plan or WPL, as the mission commands take (usv_companion.mission.formats)
        mission, notes = load_any_mission(settings.mission)
        for n in notes:
            print(f"usv-companion: note: {n}", file=sys.stderr)
        return mission
    from ..mission.exchange import fetch_vehicle_mission

    print(
        f"usv-companion: downloading the vehicle's mission on {settings.connect}", file=sys.stderr
    )
    mission = fetch_vehicle_mission(settings.connect, signing=settings.signing)
    print(
        f"usv-companion: vehicle mission: {len(mission.legs)} leg"
        f"{'' if len(mission.legs) == 1 else 's'}, {mission.path.length:.0f} m",
        file=sys.stderr,
    )
    return mission


def setup_logging(verbose: bool) -> logging.handlers.QueueListener:
    """stderr logging through a queue: the event loop only ever puts records on it."""
    q: queue.SimpleQueue[logging.LogRecord] = queue.SimpleQueue()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(LOG_FORMAT_VERBOSE if verbose else LOG_FORMAT))
    listener = logging.handlers.QueueListener(q, handler, respect_handler_level=False)
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    root.addHandler(logging.handlers.QueueHandler(q))
    root.setLevel(logging.DEBUG if verbose else logging.INFO)
    listener.start()
    return listener


def build_hooks(settings: RunSettings) -> tuple[DaemonHooks, list[Any]]:
    """systemd notify and watchdog, and MAVLink signing when configured. (hooks, closers)"""
    from ..sdnotify import Notifier, WatchdogPinger

    notifier = Notifier()
    pinger = WatchdogPinger(notifier, max_lateness_s=0.5 / settings.rate)
    hooks = DaemonHooks()
    closers: list[Any] = [notifier]
    if notifier.enabled:

        def on_tick(tick: Any, on_time: bool) -> None:
            if on_time:
                pinger.tick(tick.start, tick.lateness)

        def on_state(state: State, reason: str) -> None:
            notifier.status(f"{state.value}" + (f": {reason}" if reason else ""))

        hooks.on_tick = on_tick
        hooks.on_state = on_state
        hooks.on_ready = lambda: notifier.ready("READY: waiting to engage")
        hooks.on_stopping = lambda: notifier.stopping("stopping")
    if settings.signing is not None:
        _add_signing(settings, hooks)
    return hooks, closers


def _add_signing(settings: RunSettings, hooks: DaemonHooks) -> None:
    from ..mavlink.signing import SignatureMonitor, Signer, TimestampStore, load_key

    sig = settings.signing
    assert sig is not None
    signer = Signer(load_key(sig.key_file), sig.link_id, TimestampStore(sig.timestamp_file))
    monitor = SignatureMonitor(sig.key_file)
    links: list[Any] = []

    def configure_link(link: Any) -> None:
        links.append(link)
        link.add_mavlink_setup(lambda mav, is_sender: signer.apply(mav, sign_outgoing=True))

    def on_heartbeat() -> None:
        for link in links:
            signer.refresh(link.mavlink_objects())
        problem = monitor.problem()
        if problem is not None:
            raise UsvError(problem)

    def on_message(msg: Any) -> None:
        monitor.observe(msg)  # only autopilot heartbeats count, and only until one verifies

    previous_stopping = hooks.on_stopping

    def on_stopping() -> None:
        for link in links:
            signer.refresh(link.mavlink_objects(), force_save=True)
        if previous_stopping is not None:
            previous_stopping()

    hooks.configure_link = configure_link
    hooks.on_heartbeat = on_heartbeat
    hooks.on_message = on_message
    hooks.on_stopping = on_stopping


def resolve_tlog(settings: RunSettings) -> RunSettings:
    """The .tlog to write: --tlog as given, else a per-run name beside --log (or in the default
    log directory), older per-run ones rotated away; none with --no-tlog."""
    if not settings.record_tlog:
        return dataclasses.replace(settings, tlog=None)
    if settings.tlog:
        return settings
    directory = (
        os.path.dirname(os.path.abspath(settings.log)) if settings.log else default_log_dir()
    )
    try:
        rotate(directory, TLOG_PREFIX, ".tlog", keep=TLOG_KEEP - 1)
        path = per_run_path(directory, TLOG_PREFIX, ".tlog")
    except OSError as exc:
        raise UsvError(f"cannot create the tlog directory {directory}: {exc.strerror}") from None
    return dataclasses.replace(settings, tlog=str(path))


def run(args: argparse.Namespace) -> int:
    settings = resolve_tlog(settings_from_args(args))
    # --mission vehicle: the daemon downloads it over its own link (usv_companion.daemon.session)
    mission = None if settings.mission == "vehicle" else load_run_mission(settings)
    # a vehicle mission names no vessel (usv_companion.mission.items.items_to_document)
    vessel_name, warning = vessel_name_for(
        settings.vessel, mission.vessel if mission is not None else None
    )
    if warning is not None:
        print(f"usv-companion: warning: {warning}", file=sys.stderr)
    vessel = load_vessel(vessel_name)
    if mission is not None:  # the boat's profile wins; the mission must fit it (vessel.py)
        refusal, fit_warning = mission_fit(vessel, mission.vessel, mission.speeds.speeds)
        if fit_warning is not None:
            print(f"usv-companion: warning: {fit_warning}", file=sys.stderr)
        if refusal is not None:
            raise UsvError(refusal)
    listener = setup_logging(settings.verbose)
    hooks, closers = build_hooks(settings)
    daemon = Daemon(settings, mission, vessel, hooks=hooks)
    # Everything made so far (modules, the mission, the path, the daemon) lives for the whole
    # run: take it out of the cyclic collector's generations, so its collections only walk what
    # the service makes while it runs (less CPU per tick; benchmarks/bench_daemon.py).
    gc.collect()
    gc.freeze()
    try:
        with asyncio.Runner(loop_factory=precise_event_loop) as runner:
            code = runner.run(daemon.run())
    finally:
        listener.stop()
        for c in closers:
            c.close()
    for line in format_report(daemon.report()):
        print(line, flush=True)
    return code
