"""The ``start:`` section: the boat's initial state (simulation only) and s0 on the path."""

from __future__ import annotations

import math

from ..controller import VesselState
from ..yamlsrc import Node, Seq, did_you_mean
from .legs import MAX_PATH_M
from .readers import MAX_COORD_M, MAX_SPEED_M_S, MissionReader, show_key


def read_start(
    r: MissionReader, node: Node | None
) -> tuple[VesselState | None, Node | None, float | None]:
    if node is None:
        return None, None, None
    m = r.mapping(node, "start", " {state: {...}, s0: ...}")
    if m is None:
        return None, None, None
    r.keys(m, ("state", "s0"), "start")
    s0 = None
    s0_node = m.get("s0")
    if s0_node is not None:
        s0 = r.number(
            s0_node,
            "start",
            "s0",
            lo=-MAX_PATH_M,
            hi=MAX_PATH_M,
            rule=f"within {MAX_PATH_M / 1000:g} km of the path start",
        )
    state = None
    st = m.get("state")
    if st is not None:
        state = _state(r, st)
    return state, s0_node, s0


def _state(r: MissionReader, node: Node) -> VesselState | None:
    ctx = "start.state"
    m = r.mapping(node, ctx, " {x, y, psi_deg, u, v, r}")
    if m is None:
        return None
    pos_keys = ("lat", "lon") if r.frame_kind == "global" else ("x", "y")
    other = ("x", "y") if r.frame_kind == "global" else ("lat", "lon")
    allowed = (*pos_keys, "psi_deg", "u", "v", "r")
    ok = True
    for key, _ in m.items():
        if isinstance(key.value, str) and key.value in allowed:
            continue
        if key.value in other:
            r.err(
                key,
                f"{ctx}: {key.value} is not used in a {r.frame_kind} mission; give the "
                f"position as {' and '.join(pos_keys)}",
            )
        else:
            hint = did_you_mean(key.value, allowed)
            r.err(key, f"unknown key {show_key(key)} in {ctx}{hint}")
        ok = False
    if not ok:
        return None
    vals: dict[str, float] = {}
    limits = {
        "psi_deg": (-360.0, 360.0, "an angle between -360 and 360 degrees"),
        "u": (-MAX_SPEED_M_S, MAX_SPEED_M_S, f"a speed within +-{MAX_SPEED_M_S:g} m/s"),
        "v": (-MAX_SPEED_M_S, MAX_SPEED_M_S, f"a speed within +-{MAX_SPEED_M_S:g} m/s"),
        "r": (-10.0, 10.0, "a yaw rate within +-10 rad/s"),
    }
    for k in ("psi_deg", "u", "v", "r"):
        if k in m:
            lo, hi, rule = limits[k]
            v = r.number(m.get(k), ctx, k, lo=lo, hi=hi, rule=rule)
            if v is None:
                return None
            vals[k] = v
    x = y = 0.0
    if r.frame_kind == "global":
        if "lat" in m or "lon" in m:
            if not ("lat" in m and "lon" in m):
                r.err(m, f"{ctx}: give both lat and lon")
                return None
            p = r.point(Seq(m.mark, m.end, (m.get("lat"), m.get("lon"))), ctx, "position")  # type: ignore[arg-type]
            if p is None:
                return None
            x, y = p
    else:
        for k in ("x", "y"):
            if k in m:
                v = r.number(
                    m.get(k),
                    ctx,
                    k,
                    lo=-MAX_COORD_M,
                    hi=MAX_COORD_M,
                    rule=f"within {MAX_COORD_M / 1000:g} km of the origin",
                )
                if v is None:
                    return None
                vals[k] = v
        x, y = vals.get("x", 0.0), vals.get("y", 0.0)
    return VesselState(
        x,
        y,
        math.radians(vals.get("psi_deg", 0.0)),
        vals.get("u", 0.0),
        vals.get("v", 0.0),
        vals.get("r", 0.0),
    )
