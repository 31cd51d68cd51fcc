"""The companion service, in rooms of one idea each:

* :mod:`.engagement`: the engagement state machine (pure: ``State``, ``Conditions``,
  ``next_state``);
* :mod:`.requests`: COMMAND_LONG / PARAM_REQUEST_READ with their answers and retries;
* :mod:`.session`: start-up with the vehicle (origin, MAV_GCS_SYSID, stream rates,
  auto-engage);
* :mod:`.service`: the one TaskGroup (link, receive, tick, send, heartbeat, session, stop);
* :mod:`.runlog`: the CSV run log (bounded queue, a writer thread);
* :mod:`.report`: the exit report.
"""

from .engagement import Conditions, State, next_state
from .report import RunStats, format_report
from .requests import REQUEST_RETRIES, REQUEST_TIMEOUT_S, Requests
from .runlog import CSV_COLUMNS, CsvLog, RunLog
from .service import COMPONENT_ID, HEARTBEAT_PERIOD_S, Daemon, DaemonHooks, run_daemon
from .session import STREAMS, Session

__all__ = [
    "COMPONENT_ID",
    "CSV_COLUMNS",
    "HEARTBEAT_PERIOD_S",
    "REQUEST_RETRIES",
    "REQUEST_TIMEOUT_S",
    "STREAMS",
    "Conditions",
    "CsvLog",
    "Daemon",
    "DaemonHooks",
    "Requests",
    "RunLog",
    "RunStats",
    "Session",
    "State",
    "format_report",
    "next_state",
    "run_daemon",
]
