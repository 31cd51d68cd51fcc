"""The real ArduPilot Rover SITL (``../shared/ardupilot/ardurover``) as a test target.

``ARDUPILOT_SITL`` names either the directory that holds ``ardurover`` and its ``.parm`` files
(``.ci/run`` sets it to ``../shared/ardupilot``) or the ``ardurover`` binary itself, in which
case the ``.parm`` files are taken from the binary's directory. Without it, or without
permission for ``unshare -n``, the tests that use :func:`start_ardupilot` are skipped with the
reason.

The binary binds INADDR_ANY (tcp 5760, 5762, 5763), so it runs in a private network namespace::

    unshare -n sh -c 'ip link set lo up && exec ardurover ...'

``unshare`` and ``sh`` ``exec``, so the child's pid is ardurover's, inside the namespace. Clients
join it two ways:

* subprocesses through ``nsenter -t PID -n`` (:meth:`ArduPilotSitl.nsenter_argv`,
  :meth:`ArduPilotSitl.run_daemon`): ``nsenter`` execs too, so a signal to the child reaches
  the program itself;
* pymavlink links of the test process itself (:meth:`ArduPilotSitl.connect`): the calling
  thread enters the namespace with setns(2) just long enough to open the TCP socket, then
  returns to its own; a socket stays in the namespace it was made in.

Each test gets its own namespace with its own loopback, so tests running in parallel under
pytest-xdist never collide on port 5760.

Start-up (:func:`start_ardupilot`): ``--speedup 10`` so the EKF (about 40 s of simulated time)
is ready in a few seconds; wait for EKF_STATUS_REPORT flag EKF_POS_HORIZ_ABS (16); then
PARAM_SET SIM_SPEEDUP=1, confirmed by its PARAM_VALUE, so everything time-sensitive runs at
wall-clock rate. Tear-down: the daemon (SIGTERM, then SIGKILL), ardurover (SIGTERM, then
SIGKILL), then any process left in the namespace (SIGKILL); every wait is bounded.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from tests.support import zygote
from tests.support.daemon_proc import DaemonProcess, start_daemon

ENV_VAR = "ARDUPILOT_SITL"
HOME = "63.4389,10.3990,0,0"
HOME_LAT_DEG = 63.4389
HOME_LON_DEG = 10.3990
PORT_SERIAL0 = 5760  # the daemon's port
PORT_SERIAL1 = 5762  # the test's own link (observer, parameters)
EKF_POS_HORIZ_ABS = 16  # EKF_STATUS_REPORT flag (MAVLink common.xml, ESTIMATOR_STATUS_FLAGS)
START_SPEEDUP = 10
CLONE_NEWNET = 0x40000000
OBSERVER_SYSID = 250  # not MAV_GCS_SYSID: the test's link is not a GCS

FRAMES: dict[str, tuple[str, tuple[str, ...]]] = {
    # frame: (--model, default parameter files in order)
    "motorboat": ("motorboat", ("rover.parm", "calm-boat.parm")),
    "motorboat-skid": ("motorboat-skid", ("rover.parm", "calm-boat.parm", "rover-skid.parm")),
}


def sitl_paths() -> tuple[Path, Path]:
    """(ardurover binary, directory of the .parm files), or skip the test with the reason."""
    value = os.environ.get(ENV_VAR)
    if not value:
        pytest.skip(
            f"{ENV_VAR} not set: point it at the directory holding ardurover and its .parm "
            "files (e.g. ../shared/ardupilot), or at the binary"
        )
    path = Path(value).resolve()
    binary = path / "ardurover" if path.is_dir() else path
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        pytest.skip(f"{ENV_VAR}={value}: no executable ardurover at {binary}")
    for tool in ("unshare", "nsenter", "ip"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: ArduPilot SITL needs a private network namespace")
    probe = subprocess.run(
        ["unshare", "-n", "ip", "link", "set", "lo", "up"],
        capture_output=True,
        text=True,
        timeout=10,
    )
    if probe.returncode != 0:
        pytest.skip(
            "unshare -n not permitted here (ArduPilot SITL binds INADDR_ANY and must run in a "
            f"private network namespace): {probe.stderr.strip()}"
        )
    return binary, binary.parent


_libc = ctypes.CDLL(None, use_errno=True)


def _setns(fd: int) -> None:
    if _libc.setns(fd, CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


@contextlib.contextmanager
def _in_netns(pid: int) -> Iterator[None]:
    """The calling thread in the network namespace of ``pid`` for the block (setns(2))."""
    own = os.open(f"/proc/self/task/{threading.get_native_id()}/ns/net", os.O_RDONLY)
    target = os.open(f"/proc/{pid}/ns/net", os.O_RDONLY)
    try:
        _setns(target)
        try:
            yield
        finally:
            _setns(own)
    finally:
        os.close(target)
        os.close(own)


def wait_message(
    link: Any,
    kind: str | list[str],
    timeout: float,
    condition: Callable[[Any], bool] | None = None,
) -> Any:
    """The first message of ``kind`` that meets ``condition`` within ``timeout`` s, or None."""
    deadline = time.monotonic() + timeout
    while (remaining := deadline - time.monotonic()) > 0:
        msg = link.recv_match(type=kind, blocking=True, timeout=min(remaining, 0.5))
        if msg is not None and (condition is None or condition(msg)):
            return msg
    return None


def request_interval(link: Any, msg_id: int, rate_hz: float) -> None:
    """MAV_CMD_SET_MESSAGE_INTERVAL on this link (fire and forget; the stream shows it)."""
    link.mav.command_long_send(
        link.target_system,
        link.target_component,
        mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        0,
        msg_id,
        1e6 / rate_hz,
        0,
        0,
        0,
        0,
        0,
    )


def read_param(link: Any, name: str, timeout: float = 3.0, tries: int = 3) -> float | None:
    """A parameter from the vehicle's own PARAM interface (PARAM_REQUEST_READ -> PARAM_VALUE);
    None when the vehicle does not answer (an unknown name gets no PARAM_VALUE)."""
    for _ in range(tries):
        link.mav.param_request_read_send(
            link.target_system, link.target_component, name.encode(), -1
        )
        msg = wait_message(link, "PARAM_VALUE", timeout / tries, lambda m: m.param_id == name)
        if msg is not None:
            return float(msg.param_value)
    return None


def set_param(link: Any, name: str, value: float, timeout: float = 5.0) -> float:
    """PARAM_SET, confirmed by the PARAM_VALUE that echoes it; raises if never confirmed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        link.mav.param_set_send(
            link.target_system,
            link.target_component,
            name.encode(),
            value,
            mavutil.mavlink.MAV_PARAM_TYPE_REAL32,
        )
        msg = wait_message(
            link,
            "PARAM_VALUE",
            min(1.0, max(0.05, deadline - time.monotonic())),
            lambda m: m.param_id == name,
        )
        if msg is not None and abs(msg.param_value - value) < 1e-6:
            return float(msg.param_value)
    raise AssertionError(f"PARAM_SET {name}={value} was not confirmed within {timeout} s")


@dataclass
class ArduPilotSitl:
    """A running ardurover in its own network namespace (see the module docstring)."""

    proc: subprocess.Popen[bytes]
    workdir: Path
    frame: str
    log_path: Path
    links: list[Any] = field(default_factory=list)
    children: list[subprocess.Popen[Any]] = field(default_factory=list)
    link: Any = None  # the test's own link on SERIAL1 (5762), set by start_ardupilot
    ready_s: float = 0.0  # wall time from start to EKF_POS_HORIZ_ABS

    @property
    def pid(self) -> int:
        return self.proc.pid

    def nsenter_argv(self) -> list[str]:
        """Prefix that runs a command in this namespace."""
        return ["nsenter", "-t", str(self.pid), "-n", "--"]

    def connect(self, port: int, source_system: int = OBSERVER_SYSID, timeout: float = 10.0) -> Any:
        """A pymavlink link of this process to tcp:127.0.0.1:PORT inside the namespace, after
        the vehicle's first HEARTBEAT (its target_system is then set)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                with _in_netns(self.pid):
                    link = mavutil.mavlink_connection(
                        f"tcp:127.0.0.1:{port}",
                        source_system=source_system,
                        source_component=mavutil.mavlink.MAV_COMP_ID_MISSIONPLANNER,
                        autoreconnect=False,
                    )
                break
            except OSError:  # not listening yet
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise
                time.sleep(0.1)
        self.links.append(link)
        hb = wait_message(
            link,
            "HEARTBEAT",
            max(0.5, deadline - time.monotonic()),
            lambda m: m.get_srcComponent() == 1 and m.type != mavutil.mavlink.MAV_TYPE_GCS,
        )
        if hb is None:
            raise AssertionError(f"no HEARTBEAT from ardurover on port {port}; {self.log_tail()}")
        link.target_system = hb.get_srcSystem()
        link.target_component = hb.get_srcComponent()
        return link

    def popen(self, argv: list[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """A subprocess in this namespace; it is stopped at tear-down."""
        proc = zygote.Popen([*self.nsenter_argv(), *argv], **kwargs)
        self.children.append(proc)
        return proc

    def run_daemon(self, *args: str) -> DaemonProcess:
        """``usv-companion run ARGS`` in this namespace, its log read as in daemon_proc; it is
        stopped at tear-down."""
        d = start_daemon(list(args), prefix=self.nsenter_argv())
        self.children.append(d.proc)
        return d

    def log_tail(self, lines: int = 30) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()[-lines:]
        except OSError:
            return "(no ardurover log)"
        return "ardurover log:\n" + "\n".join(text)

    def _namespace_pids(self) -> list[int]:
        """Processes other than ardurover still in its network namespace (by ns inode)."""
        try:
            ns = os.stat(f"/proc/{self.pid}/ns/net").st_ino
        except OSError:
            return []
        own = os.stat("/proc/self/ns/net").st_ino
        if ns == own:
            return []  # never sweep the test's own namespace
        found = []
        for entry in os.listdir("/proc"):
            if not entry.isdigit() or int(entry) == self.pid:
                continue
            with contextlib.suppress(OSError):
                if os.stat(f"/proc/{entry}/ns/net").st_ino == ns:
                    found.append(int(entry))
        return found

    def stop(self) -> None:
        for link in self.links:
            with contextlib.suppress(Exception):
                link.close()
        for child in self.children:
            _stop(child)
        strays = self._namespace_pids()
        for pid in strays:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        _stop(self.proc)


def _stop(proc: subprocess.Popen[Any], grace: float = 5.0) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=grace)
    for s in (proc.stdin, proc.stdout, proc.stderr):
        if s is not None:
            with contextlib.suppress(Exception):
                s.close()


@contextlib.contextmanager
def start_ardupilot(
    frame: str, ekf_timeout: float = 30.0, extra_defaults: tuple[str, ...] = ()
) -> Iterator[ArduPilotSitl]:
    """ardurover on ``frame`` (a key of FRAMES) in its own namespace, with its EKF's absolute
    position and SIM_SPEEDUP=1; stopped on leaving the block. ``extra_defaults`` are more
    ``.parm`` files of the SITL directory, loaded after the frame's (e.g. ``motorboat.parm``
    for its wind and waves)."""
    binary, parm_dir = sitl_paths()
    model, parms = FRAMES[frame]
    parms = (*parms, *extra_defaults)
    defaults = ",".join(str(parm_dir / p) for p in parms)
    workdir = Path(tempfile.mkdtemp(prefix=f"ardurover-{frame}-"))
    log_path = workdir / "ardurover.log"
    argv = [
        "unshare",
        "-n",
        "sh",
        "-c",
        'ip link set lo up && exec "$0" "$@"',
        str(binary),
        "--model",
        model,
        "-I0",
        "-w",
        "--speedup",
        str(START_SPEEDUP),
        "--serial0",
        "tcp:0",
        "--defaults",
        defaults,
        "--home",
        HOME,
    ]
    t0 = time.monotonic()
    with open(log_path, "wb") as log_fh:
        proc = subprocess.Popen(
            argv,
            cwd=str(workdir),
            stdin=subprocess.DEVNULL,
            stdout=log_fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    sitl = ArduPilotSitl(proc=proc, workdir=workdir, frame=frame, log_path=log_path)
    try:
        # the namespace exists once the child has replaced sh with ardurover
        deadline = time.monotonic() + 10.0
        while Path(f"/proc/{proc.pid}/exe").resolve() != binary:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"ardurover did not start; {sitl.log_tail()}")
            time.sleep(0.05)
        link = sitl.connect(PORT_SERIAL1)
        sitl.link = link
        request_interval(link, mavutil.mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5.0)
        ekf = wait_message(
            link, "EKF_STATUS_REPORT", ekf_timeout, lambda m: m.flags & EKF_POS_HORIZ_ABS
        )
        if ekf is None:
            raise AssertionError(
                f"EKF_STATUS_REPORT never had EKF_POS_HORIZ_ABS within {ekf_timeout} s"
            )
        set_param(link, "SIM_SPEEDUP", 1.0)
        sitl.ready_s = time.monotonic() - t0
        yield sitl
    finally:
        sitl.stop()
        shutil.rmtree(workdir, ignore_errors=True)


@pytest.fixture
def ardupilot_sitl(request: pytest.FixtureRequest) -> Iterator[ArduPilotSitl]:
    """A ready ardurover; the frame is the test's indirect parameter (default motorboat).

    Import it into a test module (``from tests.support.ardupilot import ardupilot_sitl``) and
    parametrize with ``@pytest.mark.parametrize("ardupilot_sitl", [...], indirect=True)``.
    """
    frame = getattr(request, "param", "motorboat")
    with start_ardupilot(frame) as sitl:
        yield sitl
