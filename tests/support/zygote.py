"""Start the project's own commands for a test without paying for a new interpreter each time.

About two hundred tests start ``python -m usv_companion.cli ...`` or ``python -m sitl.cli ...``
(the daemon, usv-sitl, a one-shot command). Each start costs 0.25-0.3 s of CPU, nearly all of
it importing numpy, the MAVLink dialect and yaml: a minute of the suite's CPU on two cores.

A *zygote* is one interpreter per test process (each xdist worker) that has imported those
once. For each start it forks a child, which takes the test's stdin/stdout/stderr (passed as
file descriptors over a unix socket), cwd, environment and argv, and then runs the module as
``python -m`` does (``runpy``, as ``__main__``), exiting as that interpreter would (its atexit
handlers, thread joins and stream flushes, its exit code or signal). The child is a separate
process running the real code; the test holds a :class:`Popen` (a ``subprocess.Popen`` whose
pid is the child's, so ``send_signal``/``os.kill`` reach it) whose exit status the zygote, the
child's parent, reports over the socket.

What a forked child shares with its zygote, and how each is made the same as a fresh start:

* already imported modules: only ones whose import reads nothing but the variables compared
  below, and neither entry module itself (``python -m`` runs it fresh as ``__main__``);
* the environment read at import (``MAVLINK20``, ``MAVLINK_DIALECT``, ``PYTHON*``, the locale,
  the BLAS thread counts): a child whose environment differs there is started by exec; what the
  imports themselves wrote into ``os.environ`` is written into the child's environment again;
* sys.path: rebuilt from the child's cwd and PYTHONPATH, and every pre-imported top-level
  package must resolve to the same file from it (else exec);
* stdio: built anew on fds 0-2 as the interpreter builds them (``PYTHONUNBUFFERED`` read from
  the child's environment);
* random state: ``random`` reseeds itself in a forked child; numpy's legacy global generator is
  reseeded here; the hash seed is the zygote's (random per zygote, not per child);
* the objects the imports made are frozen out of the cyclic collector (``gc.freeze``): they live
  as long as the process anyway, as a fresh interpreter's modules do;
* signal handlers, threads, logging handlers, open files: the zygote checks after its imports
  that it has none beyond a fresh interpreter's and its own sockets, which the child closes.

Tests that check a fresh interpreter itself (what importing the CLI loads, that the console
script runs, the README's commands in a clean tree) keep ``subprocess`` and exec: the list is
in the docstring of :func:`run`. Any request the zygote cannot serve
faithfully (another program, ``pass_fds``, ``preexec_fn``, a different environment at import,
no zygote) is started by ``subprocess.Popen``'s own exec, so a test never depends on it.
``USV_TEST_ZYGOTE=0`` in the environment execs everything (to compare; tests/test_zygote.py,
which checks the zygote itself, then fails).
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]

# The modules a child may run (``python -m NAME``): the two console scripts' modules.
ENTRY_MODULES = ("usv_companion.cli", "sitl.cli")

# Imported once in the zygote: what the entry modules and every sub-command import at the top.
PRELOAD = ("usv_companion.cli", "sitl.cli", "pymavlink.dialects.v20.ardupilotmega")

# Environment read while importing: a child whose values differ from the zygote's is exec'd.
_ENV_PREFIXES = ("PYTHON", "LC_", "MAVLINK", "OPENBLAS", "OMP_", "MKL_", "NUMPY")
_ENV_NAMES = ("LANG", "LANGUAGE", "TZ")  # TZ: time.tzname is set at import
_ENV_HANDLED = ("PYTHONPATH", "PYTHONUNBUFFERED")  # rebuilt in the child from its own env

_MAX_MSG = 1 << 20
LEAK_GRACE_S = 2.0  # at the session's end, a child still running gets SIGTERM, then SIGKILL


def _import_env_keys(env: dict[str, str]) -> set[str]:
    return {
        k for k in env if (k.startswith(_ENV_PREFIXES) or k in _ENV_NAMES) and k not in _ENV_HANDLED
    }


def _pythonpath(env: dict[str, str]) -> list[str]:
    return [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]


# --- the zygote (runs in its own interpreter) --------------------------------------------------


def _open_fds() -> set[int]:
    return {int(name) for name in os.listdir("/proc/self/fd")}


def _zygote_main() -> None:
    """Entry point of the zygote process (``python -c``); returns only in a forked child, after
    which that child runs the requested module and exits as that interpreter."""
    listen_fd = int(sys.argv[1])
    request = _serve(listen_fd)
    _run_child(request)


def _fresh_state() -> dict[str, Any]:
    import signal

    return {
        "signals": {s: signal.getsignal(s) for s in signal.valid_signals() if s not in (9, 19)},
        "threads": threading.active_count(),
    }


def _serve(listen_fd: int) -> dict[str, Any]:
    import gc
    import importlib
    import logging
    import selectors

    env_before = dict(os.environ)
    fresh = _fresh_state()
    fds_before = _open_fds()
    reason = ""
    try:
        for name in PRELOAD:
            importlib.import_module(name)
        import numpy.random  # noqa: F401  (reseeded in each child)
    except Exception as exc:
        reason = f"preload failed: {exc!r}"
    # python -m runs the entry module fresh as __main__: forget the imported copies
    for name in ENTRY_MODULES:
        sys.modules.pop(name, None)
        package, _, attr = name.rpartition(".")
        if package in sys.modules and hasattr(sys.modules[package], attr):
            delattr(sys.modules[package], attr)
    state = _fresh_state()
    if not reason and state != fresh:
        reason = f"imports changed signal handlers or started threads: {state} != {fresh}"
    if not reason and logging.getLogger().handlers:
        reason = "imports configured logging"
    if not reason and _open_fds() - fds_before - {listen_fd}:
        reason = f"imports left files open: {sorted(_open_fds() - fds_before)}"
    env_after = dict(os.environ)
    import_env = {
        k for k in set(env_before) | set(env_after) if env_before.get(k) != env_after.get(k)
    }
    # sys.path of a fresh ``python -m``: [cwd, *PYTHONPATH, *the rest]; here sys.path[0] is ''
    base_path = sys.path[1 + len(_pythonpath(env_before)) :]
    if sys.path[1 : 1 + len(_pythonpath(env_before))] != _pythonpath(env_before):
        reason = reason or f"unexpected sys.path {sys.path}"
    # top-level modules and where they came from (the zygote's own package aside)
    preloaded = {
        name: mod.__spec__.origin
        for name, mod in list(sys.modules.items())
        if "." not in name
        and name not in ("tests", "__main__")
        and getattr(mod, "__spec__", None) is not None
        and mod.__spec__.origin not in (None, "built-in")
    }
    if not hasattr(os, "pidfd_open"):
        reason = reason or "no os.pidfd_open"
    # What the imports made is kept for good: out of the collector's sight, so that neither its
    # runs nor the child's exit write to (and so copy) every page shared with the zygote. This
    # took a child's exit from about 0.09 s of CPU to 0.03 s (the gc.freeze documentation).
    gc.collect()
    gc.freeze()

    sys.stdout.write("ready\n" if not reason else f"unavailable {reason}\n")
    sys.stdout.flush()
    if reason:
        sys.exit(0)

    listener = socket.socket(fileno=listen_fd)
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ, "accept")
    sel.register(0, selectors.EVENT_READ, "life")
    children: dict[int, tuple[int, socket.socket, list[str]]] = {}  # pidfd -> pid, conn, argv
    alive = True
    kill_at: float | None = None  # after the session: when the children still left get SIGKILL
    while alive or children:
        timeout = None if kill_at is None else max(0.0, kill_at - time.monotonic())
        events = sel.select(timeout)
        if kill_at is not None and not events and time.monotonic() >= kill_at:
            for pidfd in children:
                with contextlib.suppress(OSError):
                    signal.pidfd_send_signal(pidfd, signal.SIGKILL)
            kill_at = math.inf
        for key, _ in events:
            if key.data == "life":
                if not os.read(0, 4096):  # the test process closed our stdin or died
                    alive = False
                    sel.unregister(0)
                    sel.unregister(listener)
                    listener.close()
                    # a child still running now is one a test did not stop: stop it (SIGTERM,
                    # SIGKILL after LEAK_GRACE_S, by pidfd: never another process) and say so
                    for pidfd, (pid, _, argv) in children.items():
                        sys.stdout.write(f"leaked {pid} {json.dumps(argv)}\n")
                        with contextlib.suppress(OSError):
                            signal.pidfd_send_signal(pidfd, signal.SIGTERM)
                    sys.stdout.flush()
                    kill_at = time.monotonic() + LEAK_GRACE_S
            elif key.data == "accept":
                conn, _ = listener.accept()
                try:
                    msg, fds, _, _ = socket.recv_fds(conn, _MAX_MSG, 3)
                    req = json.loads(msg)
                except (OSError, ValueError):
                    conn.close()
                    continue
                why = _refuse(req, env_before, import_env)
                if why:
                    _send(conn, {"fallback": why})
                    conn.close()
                    for fd in fds:
                        os.close(fd)
                    continue
                pid = os.fork()
                if pid == 0:
                    # the child: drop the zygote's sockets, then set up the test's process
                    sel.close()
                    listener.close()
                    for _, c, _ in children.values():
                        c.close()
                    for pidfd in children:
                        os.close(pidfd)
                    req["_fds"] = fds
                    req["_conn"] = conn
                    req["_import_env"] = {k: env_after.get(k) for k in import_env}
                    req["_base_path"] = base_path
                    req["_preloaded"] = preloaded
                    return req
                for fd in fds:
                    os.close(fd)
                pidfd = os.pidfd_open(pid)
                children[pidfd] = (pid, conn, [req["module"], *req["args"]])
                sel.register(pidfd, selectors.EVENT_READ, "child")
            else:
                pidfd = key.fd
                pid, conn, _ = children.pop(pidfd)
                sel.unregister(pidfd)
                os.close(pidfd)
                _, status, usage = os.wait4(pid, 0)
                _send(conn, {"exit": status, "cpu": usage.ru_utime + usage.ru_stime})
                conn.close()
    sys.exit(0)


def _refuse(req: dict[str, Any], env_zygote: dict[str, str], import_env: set[str]) -> str:
    """Why this request cannot be served as a fresh interpreter would run it ('' if it can)."""
    env = req["env"]
    keys = _import_env_keys(env) | _import_env_keys(env_zygote) | import_env
    for k in sorted(keys):
        if env.get(k) != env_zygote.get(k):
            return f"${k} differs from the zygote's"
    return ""


def _send(conn: socket.socket, obj: dict[str, Any]) -> None:
    with contextlib.suppress(OSError):  # the test process went away: nobody to tell
        conn.send(json.dumps(obj).encode())


def _enter_netns(pid: int) -> None:
    """setns(2) into the network namespace of ``pid`` (this process has one thread)."""
    import ctypes

    fd = os.open(f"/proc/{pid}/ns/net", os.O_RDONLY)
    try:
        if ctypes.CDLL(None, use_errno=True).setns(fd, 0x40000000) != 0:  # CLONE_NEWNET
            err = ctypes.get_errno()
            raise OSError(err, f"setns into the network namespace of {pid}: {os.strerror(err)}")
    finally:
        os.close(fd)


def _run_child(req: dict[str, Any]) -> None:
    """In the forked child: become the requested process, then run the module as __main__."""
    import builtins
    import io
    import runpy
    import types

    conn: socket.socket = req["_conn"]
    try:
        fds = req["_fds"]
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
        for fd in set(fds):
            if fd > 2:
                os.close(fd)
        if req["netns_pid"] is not None:  # what nsenter -t PID -n does before its exec
            _enter_netns(req["netns_pid"])
        os.chdir(req["cwd"])
        if req["start_new_session"]:
            os.setsid()
        env = dict(req["env"])
        for k, v in req["_import_env"].items():
            if v is None:
                env.pop(k, None)
            else:
                env[k] = v
        os.environ.clear()
        os.environ.update(env)
        sys.path[:] = [os.getcwd(), *_pythonpath(env), *req["_base_path"]]
        sys.path_importer_cache.clear()
        for name, path in req["_preloaded"].items():
            # where a fresh interpreter would import it from: the first finder that knows it
            spec = None
            for finder in sys.meta_path:
                find = getattr(finder, "find_spec", None)
                spec = find(name, None) if find is not None else None
                if spec is not None:
                    break
            if spec is None or spec.origin != path:
                _send(conn, {"fallback": f"{name} resolves to {spec.origin} from the child's path"})
                os._exit(255)
    except OSError as exc:
        _send(conn, {"error": [exc.errno, exc.strerror, exc.filename]})
        os._exit(255)
    _send(conn, {"pid": os.getpid()})
    conn.close()

    # stdio as the interpreter creates it (Python/pylifecycle.c create_stdio)
    unbuffered = bool(os.environ.get("PYTHONUNBUFFERED"))
    streams = []
    for fd, old in ((0, sys.__stdin__), (1, sys.__stdout__), (2, sys.__stderr__)):
        assert old is not None
        write = fd != 0
        buffered = not (unbuffered and write)
        mode = "wb" if write else "rb"
        raw_or_buf = open(fd, mode, buffering=-1 if buffered else 0, closefd=False)  # noqa: SIM115
        raw = raw_or_buf.raw if buffered else raw_or_buf  # type: ignore[union-attr]
        streams.append(
            io.TextIOWrapper(
                raw_or_buf,  # type: ignore[arg-type]
                encoding=old.encoding,
                errors=old.errors,
                newline="\n",
                line_buffering=buffered and (raw.isatty() or fd == 2),
                write_through=not buffered,
            )
        )
    sys.stdin, sys.stdout, sys.stderr = streams
    sys.__stdin__, sys.__stdout__, sys.__stderr__ = streams

    np_random = sys.modules.get("numpy.random")
    if np_random is not None:
        np_random.seed()  # the legacy global generator, as fresh as a new interpreter's

    main = types.ModuleType("__main__")
    main.__builtins__ = builtins  # type: ignore[attr-defined]
    sys.modules["__main__"] = main
    sys.argv[:] = ["-m", *req["args"]]
    runpy._run_module_as_main(req["module"], alter_argv=True)  # type: ignore[attr-defined]


# --- the test's side -------------------------------------------------------------------------


class _Zygote:
    def __init__(self) -> None:
        self.dir = tempfile.mkdtemp(prefix="usv-zygote-")
        self.path = os.path.join(self.dir, "s")
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        listener.bind(self.path)
        listener.listen(64)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p
        )
        env.pop("PYTHONUNBUFFERED", None)
        self.env = env
        try:
            self.proc: subprocess.Popen[bytes] = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    "from tests.support.zygote import _zygote_main; _zygote_main()",
                    str(listener.fileno()),
                ],
                cwd=str(REPO_ROOT),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=env,
                pass_fds=[listener.fileno()],
            )
        finally:
            listener.close()
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], 60.0)
        line = self.proc.stdout.readline().decode() if ready else "no answer within 60 s"
        self.ok = line == "ready\n"
        self.why = line.strip()
        if not self.ok:
            self.stop()

    def stop(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=LEAK_GRACE_S + 10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        if self.proc.stdout is not None:
            leaked = [ln.decode().strip() for ln in self.proc.stdout.readlines()]
            self.proc.stdout.close()
            for ln in leaked:  # a test broke "every process a test starts, it stops"
                if ln.startswith("leaked "):
                    print(
                        f"tests/support/zygote.py: stopped a {ln} (no test stopped it)",
                        file=sys.__stderr__,
                    )
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            self.proc.stdin.close()
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.rmdir(self.dir)


# CPU seconds (user + system) of the children this process had forked by its zygote and that
# have exited: they are the zygote's children, so not in this process's RUSAGE_CHILDREN.
CHILD_CPU = 0.0

_lock = threading.Lock()
_zygote: _Zygote | None = None
_pid = -1  # the process that started _zygote (a forked test process must start its own)


def _get() -> _Zygote | None:
    global _zygote, _pid
    if os.environ.get("USV_TEST_ZYGOTE", "1") == "0":
        return None
    with _lock:
        if _pid != os.getpid():
            _zygote, _pid = None, os.getpid()
            try:
                _zygote = _Zygote()
            except OSError:
                _zygote = None
        return _zygote if _zygote is not None and _zygote.ok else None


def shutdown() -> None:
    """Stop this process's zygote (a child still running gets SIGTERM, then SIGKILL, and is
    named: see ``LEAK_GRACE_S``); a later command starts a new one."""
    global _zygote, _pid
    with _lock:
        if _zygote is not None and _pid == os.getpid() and _zygote.ok:
            _zygote.stop()
        _zygote, _pid = None, None


atexit.register(shutdown)


def _entry(args: Any) -> tuple[str, list[str], int | None] | None:
    """(module, its arguments, the pid whose network namespace to enter or None) if ``args``
    is ``[sys.executable, '-m', ENTRY, ...]``, or that after ``nsenter -t PID -n --`` (how the
    ArduPilot tests start a command in the autopilot's namespace: tests/support/ardupilot.py)."""
    if isinstance(args, (str, bytes, os.PathLike)):
        return None
    argv = [a if isinstance(a, str) else os.fsdecode(a) for a in args]
    netns = None
    if argv[:2] == ["nsenter", "-t"] and argv[3:5] == ["-n", "--"] and argv[2:3][0].isdigit():
        netns, argv = int(argv[2]), argv[5:]
    if (
        len(argv) >= 3
        and argv[0] == sys.executable
        and argv[1] == "-m"
        and argv[2] in ENTRY_MODULES
    ):
        return argv[2], argv[3:], netns
    return None


class Popen(subprocess.Popen):  # type: ignore[type-arg]
    """``subprocess.Popen``; ``python -m`` of an entry module is forked from the zygote."""

    _zconn: socket.socket | None = None

    @property
    def forked(self) -> bool:
        """Whether the zygote forked this process (else it was exec'd, as subprocess does)."""
        return self._zconn is not None

    def _execute_child(  # type: ignore[override]
        self,
        args: Any,
        executable: Any,
        preexec_fn: Any,
        close_fds: bool,
        pass_fds: Any,
        cwd: Any,
        env: Any,
        startupinfo: Any,
        creationflags: int,
        shell: bool,
        p2cread: int,
        p2cwrite: int,
        c2pread: int,
        c2pwrite: int,
        errread: int,
        errwrite: int,
        restore_signals: bool,
        gid: Any,
        gids: Any,
        uid: Any,
        umask: int,
        start_new_session: bool,
        *rest: Any,
    ) -> None:
        everything = (
            args, executable, preexec_fn, close_fds, pass_fds, cwd, env, startupinfo,
            creationflags, shell, p2cread, p2cwrite, c2pread, c2pwrite, errread, errwrite,
            restore_signals, gid, gids, uid, umask, start_new_session, *rest,
        )  # fmt: skip
        self._zlock = threading.Lock()
        entry = _entry(args)
        plain = (
            entry is not None
            and executable is None
            and preexec_fn is None
            and close_fds
            and not pass_fds
            and not shell
            and gid is None
            and gids is None
            and uid is None
            and umask < 0
            and all(r in (None, -1) for r in rest)  # process_group (3.11+)
        )
        zygote = _get() if plain else None
        if zygote is None or entry is None:
            super()._execute_child(*everything)
            return
        child_env = {
            os.fsdecode(k): os.fsdecode(v) for k, v in (os.environ if env is None else env).items()
        }
        req = {
            "module": entry[0],
            "args": entry[1],
            "cwd": os.path.abspath(os.fspath(cwd)) if cwd is not None else os.getcwd(),
            "env": child_env,
            "start_new_session": bool(start_new_session),
            "netns_pid": entry[2],
        }
        fds = [p2cread if p2cread != -1 else 0, c2pwrite if c2pwrite != -1 else 1,
               errwrite if errwrite != -1 else 2]  # fmt: skip
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            conn.settimeout(30.0)
            conn.connect(zygote.path)
            socket.send_fds(conn, [json.dumps(req).encode()], fds)
            reply = json.loads(conn.recv(_MAX_MSG) or b'{"fallback": "the zygote closed"}')
        except (OSError, ValueError) as exc:
            reply = {"fallback": f"the zygote did not answer: {exc!r}"}
        if "pid" not in reply:
            conn.close()
            if "error" in reply:
                self._close_pipe_fds(p2cread, p2cwrite, c2pread, c2pwrite, errread, errwrite)
                code, text, filename = reply["error"]
                raise OSError(code, text, filename)
            super()._execute_child(*everything)
            return
        self.pid = int(reply["pid"])
        self._zconn = conn
        self._child_created = True
        self._close_pipe_fds(p2cread, p2cwrite, c2pread, c2pwrite, errread, errwrite)

    def _zrecv(self, timeout: float | None) -> bool:
        """Read the exit status if it arrives within ``timeout`` (None: block); caller holds
        ``_zlock``."""
        conn = self._zconn
        assert conn is not None
        conn.settimeout(timeout)
        try:
            msg = conn.recv(_MAX_MSG)
        except (TimeoutError, BlockingIOError):
            return False
        if not msg:
            raise subprocess.SubprocessError(
                f"the test zygote went away before child {self.pid} exited"
            )
        reply = json.loads(msg)
        global CHILD_CPU
        CHILD_CPU += float(reply.get("cpu", 0.0))
        self.returncode = os.waitstatus_to_exitcode(int(reply["exit"]))
        conn.close()
        return True

    def _internal_poll(self, _deadstate: Any = None, *args: Any, **kwargs: Any) -> int | None:
        if self._zconn is None:
            return super()._internal_poll(_deadstate, *args, **kwargs)  # type: ignore[misc]
        if self.returncode is None and self._zlock.acquire(False):
            try:
                if self.returncode is None:
                    self._zrecv(0.0)
            except (OSError, subprocess.SubprocessError):
                if _deadstate is not None:
                    self.returncode = _deadstate
            finally:
                self._zlock.release()
        return self.returncode

    def _wait(self, timeout: float | None) -> int:  # type: ignore[override]
        if self._zconn is None:
            return super()._wait(timeout)  # type: ignore[misc]
        if self.returncode is not None:
            return self.returncode
        end = None if timeout is None else time.monotonic() + timeout
        if not self._zlock.acquire(timeout=-1 if timeout is None else max(timeout, 0.0)):
            raise subprocess.TimeoutExpired(self.args, timeout)  # type: ignore[arg-type]
        try:
            if self.returncode is None:
                left = None if end is None else max(end - time.monotonic(), 0.0)
                if not self._zrecv(left):
                    raise subprocess.TimeoutExpired(self.args, timeout)  # type: ignore[arg-type]
        finally:
            self._zlock.release()
        assert self.returncode is not None
        return self.returncode


def run(
    *popenargs: Any,
    input: Any = None,
    capture_output: bool = False,
    timeout: float | None = None,
    check: bool = False,
    **kwargs: Any,
) -> subprocess.CompletedProcess[Any]:
    """``subprocess.run`` over :class:`Popen` (the same body as the standard library's).

    The tests that keep ``subprocess`` and exec, because they check a fresh interpreter or the
    installed commands themselves: test_cli_lazy (what ``import usv_companion.cli`` loads, in
    ``python -c``), test_pure_core (what importing each pure module loads, its own fork
    server from a bare interpreter), test_newcomer_cli (the installed console scripts and the
    wheel, as a user runs them), test_newcomer_demo_signals (``demo`` and its children under
    SIGTERM/SIGHUP/SIGINT, the README's main job), test_newcomer_makefile (``make`` and venvs),
    test_systemd_unit (systemd's tools), and the programs that are not ours (``mavproxy.py``,
    ``ardurover``, ``pip``). ``demo`` itself starts usv-sitl and the daemon by exec, as in
    service.

    A forked child is reaped by the zygote as soon as it exits, so its pid is free again a
    moment before the test reads the exit status (an exec'd child stays a zombie until
    waited for); signalling an exited child through :meth:`Popen.send_signal` is still a no-op
    once the status has arrived, as in ``subprocess``.
    """
    if input is not None:
        if kwargs.get("stdin") is not None:
            raise ValueError("stdin and input arguments may not both be used.")
        kwargs["stdin"] = subprocess.PIPE
    if capture_output:
        if kwargs.get("stdout") is not None or kwargs.get("stderr") is not None:
            raise ValueError("stdout and stderr arguments may not be used with capture_output.")
        kwargs["stdout"] = subprocess.PIPE
        kwargs["stderr"] = subprocess.PIPE
    with Popen(*popenargs, **kwargs) as process:
        try:
            stdout, stderr = process.communicate(input, timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            raise
        except BaseException:
            process.kill()
            raise
        retcode = process.poll()
        assert retcode is not None
        if check and retcode:
            raise subprocess.CalledProcessError(retcode, process.args, output=stdout, stderr=stderr)
    return subprocess.CompletedProcess(process.args, retcode, stdout, stderr)


__all__ = ["ENTRY_MODULES", "Popen", "run", "shutdown"]
