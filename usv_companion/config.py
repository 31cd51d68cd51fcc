"""Settings of ``usv-companion run``: defaults, the ``--config`` YAML file, the command line.

Every key of the file is a long option of ``usv-companion run`` with ``-`` written as ``_``
(``--telemetry-timeout`` is ``telemetry_timeout``), so systemd can start the service with one
file (``systemd/config.yaml`` is the annotated example). An option given on the command line
wins over the file, and the file over the defaults.

The file is checked before anything starts: an unknown key, a wrong type or a value out of
range is reported as ``FILE:LINE:COL: message`` (:mod:`usv_companion.yamlsrc`), pointing at the
offending key or value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from .errors import ConfigError
from .guidance import GUIDANCE_LAWS
from .mavlink.setpoints import OUTPUT_MODES
from .mission.readers import Reader
from .yamlsrc import Map, Node, Scalar, did_you_mean, load_located_file, unknown_keys

MIN_RATE_HZ = 1.0  # slowest control loop (Hz)
MAX_RATE_HZ = 400.0  # fastest control loop (Hz)


@dataclass(frozen=True)
class SigningSettings:
    """The ``signing:`` section: MAVLink 2 signing shared with the autopilot."""

    key_file: str
    timestamp_file: str | None = None
    link_id: int = 0


@dataclass(frozen=True)
class RunSettings:
    """Everything ``usv-companion run`` needs (SI units; see ``--help`` for each)."""

    connect: str = ""
    mission: str = ""  # a mission file, or "vehicle"
    vessel: str | None = None  # profile name or file; None: the mission's, else cybership2-paper
    rate: float = 50.0  # control loop (Hz)
    output: str = "manual-rc"
    sysid: int = 255  # our MAVLink system id
    log: str | None = None  # CSV run log: a directory, a strftime pattern or a name (one per run)
    log_keep: int = 20  # run logs kept, this run's included (files)
    log_max_mb: float = 1000.0  # run logs kept in total (MB)
    auto_engage: bool = False
    telemetry_timeout: float = 0.5  # s
    link_timeout: float = 3.0  # no message at all from the vehicle for this long: no link (s)
    telemetry_rate: float | None = None  # Hz asked of the vehicle; None: the control rate
    target_sysid: int | None = None  # the vehicle's sysid; None: the first autopilot heard
    check_gcs_sysid: bool = True  # refuse manual outputs when MAV_GCS_SYSID differs
    guided_heading_gain: float | None = None  # 1/s; None: from the mission's k2, k3
    guided_max_yaw_rate: float = 1.0  # rad/s, cap on r_d in guided-rate
    status_rate: float = 10.0  # NAMED_VALUE_FLOAT xte/ate/hdg_e (Hz)
    predict: bool = True  # predict the state to the control instant
    report_json: str | None = None  # write the exit report as JSON here
    current_observer: bool = False  # estimate the current and hand it to the law (manual outputs)
    verbose: bool = False  # debug logging
    # .tlog of every frame both ways; None: a per-run name beside the log (run resolves it)
    tlog: str | None = None
    record_tlog: bool = True  # --no-tlog (file key no_tlog: true): False
    shadow: str | None = None  # a second guidance law computed and logged, never sent
    signing: SigningSettings | None = None

    @property
    def period(self) -> float:
        return 1.0 / self.rate


def _number(lo: float, hi: float, integer: bool = False) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if isinstance(v, bool) or not isinstance(v, int | float):
            return "must be a number"
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            return "must be a whole number"
        if not math.isfinite(v) or not lo <= v <= hi:
            return f"must be in [{lo:g}, {hi:g}]"
        return None

    return check


def _text(v: Any) -> str | None:
    return None if isinstance(v, str) and v.strip() else "must be a non-empty string"


def _flag(v: Any) -> str | None:
    return None if isinstance(v, bool) else "must be true or false"


def _choice(options: tuple[str, ...]) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if isinstance(v, str) and v in options:
            return None
        return f"must be one of {', '.join(options)}" + did_you_mean(v, options)

    return check


CHECKS: dict[str, Callable[[Any], str | None]] = {
    "connect": _text,
    "mission": _text,
    "vessel": _text,
    "rate": _number(MIN_RATE_HZ, MAX_RATE_HZ),
    "output": _choice(OUTPUT_MODES),
    "sysid": _number(1, 255, integer=True),
    "log": _text,
    "log_keep": _number(1, 100_000, integer=True),
    "log_max_mb": _number(0.001, 1e9),
    "auto_engage": _flag,
    "telemetry_timeout": _number(0.02, 60.0),
    "link_timeout": _number(0.1, 600.0),
    "telemetry_rate": _number(0.5, 400.0),
    "target_sysid": _number(1, 255, integer=True),
    "check_gcs_sysid": _flag,
    "guided_heading_gain": _number(1e-3, 100.0),
    "guided_max_yaw_rate": _number(1e-3, 20.0),
    "status_rate": _number(0.1, 50.0),
    "predict": _flag,
    "report_json": _text,
    "current_observer": _flag,
    "verbose": _flag,
    "tlog": _text,
    "no_tlog": _flag,  # --no-tlog: record_tlog false
    "shadow": _choice(GUIDANCE_LAWS),
    "no_predict": _flag,  # --no-predict: the same as predict with the opposite value
}
SIGNING_KEYS = ("key_file", "timestamp_file", "link_id")
INTEGER_KEYS = ("sysid", "target_sysid", "log_keep")
FILE_KEYS = (*CHECKS, "signing")


def check_value(key: str, value: Any) -> str | None:
    """Why ``value`` is not acceptable for ``key`` (None when it is)."""
    return CHECKS[key](value)


def _coerce(key: str, value: Any) -> Any:
    if key in INTEGER_KEYS:
        return int(value)
    if key in CHECKS and CHECKS[key] in (_text, _flag):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    return value


def _signing_from_node(node: Node, file: str) -> SigningSettings:
    reader = Reader(file, ConfigError, fail_fast=True)
    if not isinstance(node, Map):
        raise reader.fail(node, "'signing' must be a mapping with key_file")
    for key in unknown_keys(node, SIGNING_KEYS):
        raise reader.fail(
            key, f"unknown key {key.value!r} in 'signing'" + did_you_mean(key.value, SIGNING_KEYS)
        )
    key_node = node.get("key_file")
    if key_node is None:
        raise reader.fail(node, "'signing' needs key_file")
    values: dict[str, Any] = {}
    for name, check in (
        ("key_file", _text),
        ("timestamp_file", _text),
        ("link_id", _number(0, 255, integer=True)),
    ):
        sub = node.get(name)
        if sub is None:
            continue
        value = sub.to_plain()
        problem = check(value)
        if problem:
            raise reader.fail(sub, f"signing.{name} {problem}")
        values[name] = int(value) if name == "link_id" else value
    return SigningSettings(**values)


def load_config_file(path: str) -> dict[str, Any]:
    """Read and check a ``--config`` file; return the settings it gives (keys of RunSettings).

    Raises
    ------
    ConfigError
        ``FILE:LINE:COL: message`` for the first problem found.
    """
    root = load_located_file(path, error=ConfigError, allow_empty=True)
    reader = Reader(path, ConfigError, fail_fast=True)
    if root is None:
        return {}
    if not isinstance(root, Map):
        raise reader.fail(root, "a config file must be a mapping of settings")
    for key in unknown_keys(root, FILE_KEYS):
        raise reader.fail(
            key, f"unknown setting {key.value!r}" + did_you_mean(key.value, FILE_KEYS)
        )
    out: dict[str, Any] = {}
    for key_node, value_node in root.items():
        key = key_node.value
        if key == "signing":
            out["signing"] = _signing_from_node(value_node, path)
            continue
        if isinstance(value_node, Scalar) and value_node.value is None:
            continue  # `key:` with nothing: the default
        value = value_node.to_plain()
        problem = check_value(key, value)
        if problem:
            raise reader.fail(value_node, f"{key} {problem}")
        if key == "no_predict":  # the file key of --no-predict; --predict's is predict
            out["predict"] = not value
            continue
        if key == "no_tlog":  # the file key of --no-tlog
            out["record_tlog"] = not value
            continue
        out[key] = _coerce(key, value)
    return out


def merge_settings(
    file_values: Mapping[str, Any], cli_values: Mapping[str, Any], where: str = "command line"
) -> RunSettings:
    """Defaults, then the file, then the command line (None in ``cli_values`` means "not given")."""
    known = {f.name for f in fields(RunSettings)}
    merged: dict[str, Any] = dict(file_values)
    for key, value in cli_values.items():
        if key not in known:
            raise ConfigError(f"unknown setting {key!r}")
        if value is None:
            continue
        if key in CHECKS:
            problem = check_value(key, value)
            if problem:
                option = "--" + key.replace("_", "-")
                raise ConfigError(f"{where}: {option} {problem}")
        merged[key] = _coerce(key, value)
    for key in ("connect", "mission"):
        if not merged.get(key):
            option = "--" + key
            raise ConfigError(
                f"{option} is required (on the command line or as '{key}:' in --config)"
            )
    settings = replace(RunSettings(), **merged)
    if settings.current_observer and settings.output == "guided-rate":
        raise ConfigError(
            "current_observer needs an output whose thrust the daemon knows (manual-rc or "
            "manual-control): in guided-rate the autopilot's own loops set the thrust"
        )
    if settings.telemetry_timeout >= settings.link_timeout:
        raise ConfigError(
            f"telemetry_timeout ({settings.telemetry_timeout:g} s) must be shorter than "
            f"link_timeout ({settings.link_timeout:g} s)"
        )
    return settings
