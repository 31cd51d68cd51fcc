"""The ``defaults:`` section: the speed, the guidance law with its gains, the control gains and
the end action; and guidance laws configured from plain mappings."""

from __future__ import annotations

import dataclasses
from typing import Any

from .. import guidance as guidance_module
from ..backstepping import BacksteppingGains
from ..errors import MissionError, UsvError
from ..guidance import LookAhead, make_guidance
from ..yamlsrc import Map, Node, Scalar, did_you_mean
from .model import END_ACTIONS
from .readers import MissionReader, show_key

DEFAULT_KEYS: tuple[str, ...] = ("speed", "guidance", "control", "end")


def _is_param(v: object) -> bool:
    return v is None or (isinstance(v, int | float | str) and not isinstance(v, bool))


def law_parameters(law: LookAhead) -> dict[str, tuple[str, object]]:
    """The settable parameters of a guidance law instance: name -> (owner, current value).

    Read from the law's dataclass fields, so laws added to :data:`GUIDANCE_LAWS` later work
    unchanged. ``owner`` is ``self`` for the law's own fields and ``base`` for those of a
    wrapped look-ahead law (the ``base`` of ILOS/ALOS), reachable by their plain names.
    """
    out: dict[str, tuple[str, object]] = {}
    if not dataclasses.is_dataclass(law):
        return out
    inner: dict[str, tuple[str, object]] = {}
    for f in dataclasses.fields(law):
        if not f.init or f.name == "name":
            continue
        v = getattr(law, f.name)
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            for g in dataclasses.fields(v):
                w = getattr(v, g.name)
                if g.init and g.name != "name" and _is_param(w):
                    inner.setdefault(g.name, (f.name, w))
        elif _is_param(v):
            out[f.name] = ("self", v)
    for k, v in inner.items():
        out.setdefault(k, v)
    return out


def configure_law(name: str, values: dict[str, object]) -> LookAhead:
    """The law ``name`` (default instance from :func:`make_guidance`) with ``values`` set.

    Raises UsvError/TypeError/ValueError from the law's own checks.
    """
    law = make_guidance(name)
    params = law_parameters(law)
    own = {k: v for k, v in values.items() if params[k][0] == "self"}
    nested: dict[str, dict[str, object]] = {}
    for k, v in values.items():
        owner = params[k][0]
        if owner != "self":
            nested.setdefault(owner, {})[k] = v
    for field_name, sub in nested.items():
        own[field_name] = dataclasses.replace(getattr(law, field_name), **sub)
    return dataclasses.replace(law, **own) if own else law  # type: ignore[type-var]


def build_guidance(spec: dict[str, Any]) -> LookAhead:
    """A guidance law from a plain mapping (``law`` plus gains); kept for callers of the
    minimal loader. Raises :class:`MissionError`."""
    spec = dict(spec)
    law = spec.pop("law", "improved-los")
    laws = guidance_module.GUIDANCE_LAWS
    if law not in laws:
        raise MissionError(f"unknown guidance law {law!r}; known: {', '.join(laws)}")
    params = law_parameters(make_guidance(law))
    unknown = [k for k in spec if k not in params]
    if unknown:
        raise MissionError(f"unknown gain {unknown[0]!r} for {law}; known: {', '.join(params)}")
    try:
        return configure_law(law, spec)
    except (TypeError, ValueError, UsvError) as exc:
        raise MissionError(f"guidance {law}: {exc}") from None


def read_defaults(
    r: MissionReader, root: Map
) -> tuple[float | None, LookAhead | None, BacksteppingGains | None, str, Node | None]:
    node = root.get("defaults")
    speed: float | None = None
    law: LookAhead | None = None
    gains: BacksteppingGains | None = None
    end = "stop"
    end_node: Node | None = None
    if node is None:
        r.err(root, "missing 'defaults' (at least defaults: {speed: ...})")
        return speed, law, gains, end, end_node
    m = r.mapping(node, "defaults")
    if m is None:
        return speed, law, gains, end, end_node
    r.keys(m, DEFAULT_KEYS, "defaults", required=("speed",), anchor=root.key_node("defaults"))
    if "speed" in m:
        speed = r.speed(m.get("speed"), "defaults")
    law = _guidance(r, m.get("guidance"))
    gains = _control(r, m.get("control"))
    end_node = m.get("end")
    if end_node is not None:
        end = r.string(end_node, "defaults", "end", END_ACTIONS, what="end action") or end
    return speed, law, gains, end, end_node


def _guidance(r: MissionReader, node: Node | None) -> LookAhead | None:
    if node is None:
        return None
    ctx = "defaults.guidance"
    laws = tuple(guidance_module.GUIDANCE_LAWS)
    if isinstance(node, Scalar):
        name = r.string(node, ctx, "law", laws, what="guidance law")
        return make_guidance(name) if name else None
    m = r.mapping(node, ctx, " such as {law: improved-los, l1: 10}")
    if m is None:
        return None
    law_node = m.get("law")
    if law_node is None:
        r.err(m, f"{ctx}: missing 'law' (one of {', '.join(laws)})")
        return None
    name = r.string(law_node, ctx, "law", laws, what="guidance law")
    if name is None:
        return None
    try:
        params = law_parameters(make_guidance(name))
    except UsvError as exc:  # pragma: no cover - a law listed but not buildable
        r.err(law_node, f"{ctx}: {exc}")
        return None
    values: dict[str, object] = {}
    ok = True
    for key, value in m.items():
        if key.value == "law":
            continue
        if not (isinstance(key.value, str) and key.value in params):
            hint = did_you_mean(key.value, list(params))
            known = f"known: {', '.join(params)}" if params else "it takes none"
            r.err(key, f"unknown gain {show_key(key)} for {name}{hint} ({known})")
            ok = False
            continue
        current = params[key.value][1]
        if isinstance(current, str):
            got: object = r.string(value, ctx, key.value)
        elif current is None and isinstance(value, Scalar) and value.value is None:
            values[key.value] = None
            continue
        else:
            got = r.number(
                value,
                ctx,
                key.value,
                lo=0.0,
                hi=1e6,
                lo_open=True,
                rule="a positive number below 1e6",
            )
        if got is None:
            ok = False
        else:
            values[key.value] = got
    if not ok:
        return None
    try:
        return configure_law(name, values)
    except (UsvError, TypeError, ValueError) as exc:
        r.err(m, f"{ctx}: {exc}")
        return None


def _control(r: MissionReader, node: Node | None) -> BacksteppingGains | None:
    if node is None:
        return None
    ctx = "defaults.control"
    m = r.mapping(node, ctx, " such as {k1: 10, k2: 20, k3: 20}")
    if m is None:
        return None
    names = tuple(f.name for f in dataclasses.fields(BacksteppingGains))
    if not r.keys(m, names, ctx):
        return None
    values: dict[str, float] = {}
    for k in names:
        if k in m:
            v = r.number(
                m.get(k),
                ctx,
                k,
                lo=0.0,
                hi=1e6,
                lo_open=True,
                rule="a positive number below 1e6",
            )
            if v is None:
                return None
            values[k] = v
    try:
        return BacksteppingGains(**values)
    except UsvError as exc:  # pragma: no cover - the checks above are stricter
        r.err(m, f"{ctx}: {exc}")
        return None
