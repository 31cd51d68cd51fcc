"""Evaluation scenarios: a mission file plus the conditions and the laws to compare.

A scenario file (``benchmarks/scenarios/*.yaml``) is separate from the mission it runs, so that
the mission stays a plain ``usv_mission: 1`` file that :func:`load_mission` reads::

    scenario: 1
    name: otter-lawnmower-current
    title: Lawnmower survey in a 0.3 m/s current
    about: >
      Why this scenario, and what to look for.
    mission: missions/otter-lawnmower.yaml      # relative to this file
    vessel: otter                              # default: the mission's
    duration_s: 760
    control: {dt_s: 0.02, plant_dt_s: 0.01}
    current: {speed_m_s: 0.3, towards_deg: 30} # direction the water flows to (NED)
    wind: {speed_m_s: 8, from_deg: 300, gust_std_m_s: 2, seed: 3}     # sitl.environment.Wind
    noise: {gps_pos_m: 0.5, gps_vel_m_s: 0.05, heading_deg: 1, seed: 1}  # SensorNoise
    monte_carlo: {runs: 200, seed: 7, s_ref_m: 60, along_m: [-40, 40], cross_m: [-30, 30],
                  heading_deg: [-180, 180], speed_m_s: 0.5, s0: reference}
    laws:                                      # the columns of the table
      - improved-los
      - {law: ilos, kappa: 0.5}
      - {label: improved-los+observer, law: improved-los, observer: true}

A law entry is a name of ``GUIDANCE_LAWS`` (built from the mission's law by ``make_guidance``)
or a mapping with ``law`` and optional ``label``, ``kappa``, ``gamma``, ``gate_m``,
``beta_max_deg``, ``reference``, ``lookahead`` (fields of the mission's improved law to
override, e.g. {l4: 20}), ``observer`` (bool, or {l1, l2}), ``governor`` (bool, or
{t_down, t_up, g_min}) and ``saturation_aware``. Errors name the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import yaml

from usv_companion.backstepping import BacksteppingGains
from usv_companion.batch import BatchConfig, BatchResult, InitialStates, simulate_batch
from usv_companion.controller import VesselState
from usv_companion.current_observer import CurrentObserver
from usv_companion.errors import MissionError, UsvError
from usv_companion.guidance import GUIDANCE_LAWS, ImprovedLOS, LookAhead, make_guidance
from usv_companion.guidance.baselines import BASELINE_LAWS, make_baseline
from usv_companion.mission.loader import load_mission
from usv_companion.mission.model import Mission
from usv_companion.speed_governor import SpeedGovernor
from usv_companion.vessel import VesselModel
from usv_companion.vessel_io import load_vessel

METRIC_COLUMNS = ("x_e", "y_e", "tau_u", "tau_r")  # what metrics() needs, at every step
PLOT_RUNS = 12  # Monte Carlo runs whose trajectories are kept for the figure
PLOT_DECIMATE = 10  # keep one logged sample in 10 for the figure


@dataclass(frozen=True)
class LawEntry:
    """One column of a scenario's table: a guidance law and the controller options."""

    label: str
    law: str
    kappa: float | None = None
    gamma: float | None = None
    gate_m: float | None = None
    beta_max: float | None = None  # rad
    reference: str | None = None
    observer: CurrentObserver | None = None
    governor: SpeedGovernor | None = None
    saturation_aware: bool = False
    lookahead: tuple[tuple[str, float], ...] = ()  # overrides of the improved law's gains

    def build(self, mission_law: LookAhead) -> LookAhead:
        if self.lookahead:
            if not isinstance(mission_law, ImprovedLOS):
                raise UsvError(f"{self.label}: 'lookahead' needs a mission with improved-los")
            mission_law = dataclasses.replace(mission_law, **dict(self.lookahead))
        if self.law in BASELINE_LAWS:
            return make_baseline(
                self.law,
                mission_law,
                kappa=self.kappa,
                gamma=self.gamma,
                guidance_reference=self.reference,  # type: ignore[arg-type]
                gate_m=self.gate_m,
                beta_max=self.beta_max,
            )
        return make_guidance(self.law, mission_law)


@dataclass(frozen=True)
class MonteCarlo:
    """Random starts around a reference point of the path (uniform distributions)."""

    runs: int
    seed: int
    s_ref_m: float
    along_m: tuple[float, float]
    cross_m: tuple[float, float]
    heading_deg: tuple[float, float]  # relative to the path tangent at s_ref
    speed_m_s: float
    s0: str  # "reference": s(0) = s_ref, or "projection"

    def initial(self, mission: Mission) -> InitialStates:
        rng = np.random.default_rng(self.seed)
        n = self.runs
        g = mission.path.eval(self.s_ref_m)
        along = rng.uniform(*self.along_m, n)
        cross = rng.uniform(*self.cross_m, n)
        heading = np.radians(rng.uniform(*self.heading_deg, n))
        c, s = math.cos(g.phi), math.sin(g.phi)
        x = g.x + along * c - cross * s
        y = g.y + along * s + cross * c
        psi = np.mod(g.phi + heading + math.pi, 2 * math.pi) - math.pi
        zero = np.zeros(n)
        s0 = np.full(n, self.s_ref_m) if self.s0 == "reference" else None
        return InitialStates(x, y, psi, zero + self.speed_m_s, zero, zero, s0=s0)


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario file."""

    name: str
    title: str
    about: str
    source: str
    mission: Mission
    vessel: VesselModel
    duration: float
    control_dt: float
    plant_dt: float
    current_ned: tuple[float, float]
    current_text: str
    wind: dict[str, float] | None
    noise: dict[str, float] | None
    monte_carlo: MonteCarlo | None
    laws: tuple[LawEntry, ...]
    conditions: tuple[str, ...] = field(default_factory=tuple)  # for the report


def _err(file: str, message: str) -> MissionError:
    return MissionError(message, file=file)


def _number(d: dict[str, Any], key: str, file: str, where: str, default: float | None = None):
    if key not in d:
        if default is None:
            raise _err(file, f"{where}: missing field {key!r}")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(file, f"{where}: field {key!r} must be a finite number, got {v!r}")
    return float(v)


def _pair(d: dict[str, Any], key: str, file: str, where: str, default: tuple[float, float]):
    v = d.get(key, list(default))
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int | float) for x in v)):
        raise _err(file, f"{where}: field {key!r} must be [low, high], got {v!r}")
    lo, hi = float(v[0]), float(v[1])
    if hi < lo:
        raise _err(file, f"{where}: field {key!r} needs low <= high, got {v!r}")
    return lo, hi


def _law_entry(item: Any, file: str, i: int) -> LawEntry:
    where = f"laws[{i}]"
    if isinstance(item, str):
        item = {"law": item}
    if not isinstance(item, dict) or "law" not in item:
        raise _err(file, f"{where}: expected a law name or a mapping with 'law'")
    known = {
        "law",
        "label",
        "kappa",
        "gamma",
        "gate_m",
        "beta_max_deg",
        "reference",
        "observer",
        "governor",
        "lookahead",
        "saturation_aware",
    }
    unknown = sorted(set(item) - known)
    if unknown:
        raise _err(
            file, f"{where}: unknown field {unknown[0]!r}; known: {', '.join(sorted(known))}"
        )
    law = item["law"]
    if law not in GUIDANCE_LAWS:
        raise _err(file, f"{where}: unknown law {law!r}; known: {', '.join(GUIDANCE_LAWS)}")
    obs = item.get("observer", False)
    observer = None
    if obs is True:
        observer = CurrentObserver()
    elif isinstance(obs, dict):
        observer = CurrentObserver(
            l1=_number(obs, "l1", file, where, 1.0), l2=_number(obs, "l2", file, where, 0.4)
        )
    elif obs is not False:
        raise _err(file, f"{where}: observer must be true, false or {{l1, l2}}")
    gov = item.get("governor", False)
    governor = None
    if gov is True:
        governor = SpeedGovernor()
    elif isinstance(gov, dict):
        governor = SpeedGovernor(
            t_down=_number(gov, "t_down", file, where, 1.0),
            t_up=_number(gov, "t_up", file, where, 5.0),
            g_min=_number(gov, "g_min", file, where, 0.3),
        )
    elif gov is not False:
        raise _err(file, f"{where}: governor must be true, false or {{t_down, t_up, g_min}}")
    look = item.get("lookahead", {})
    if not isinstance(look, dict) or not set(look) <= {"l1", "l2", "l3", "l4"}:
        raise _err(file, f"{where}: lookahead must be a mapping of l1, l2, l3, l4")
    lookahead = tuple((k, _number(look, k, file, where)) for k in sorted(look))
    opt = {k: _number(item, k, file, where) for k in ("kappa", "gamma", "gate_m") if k in item}
    beta_max = item.get("beta_max_deg")
    return LawEntry(
        label=str(item.get("label", law)),
        law=law,
        beta_max=None if beta_max is None else math.radians(float(beta_max)),
        reference=item.get("reference"),
        observer=observer,
        governor=governor,
        saturation_aware=bool(item.get("saturation_aware", False)),
        lookahead=lookahead,
        **opt,
    )


def load_scenario(file: str | FsPath) -> Scenario:
    """Read a scenario file and the mission it names."""
    name = str(file)
    try:
        doc = yaml.safe_load(FsPath(file).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise _err(name, f"cannot read scenario: {exc}") from None
    if not isinstance(doc, dict) or doc.get("scenario") != 1:
        raise _err(name, "a scenario file is a mapping with 'scenario: 1'")
    mission_rel = doc.get("mission")
    if not isinstance(mission_rel, str):
        raise _err(name, "missing field 'mission' (a usv_mission file, relative to this one)")
    mission = load_mission(FsPath(file).parent / mission_rel)
    try:
        vessel = load_vessel(str(doc.get("vessel") or mission.vessel or "cybership2-paper"))
    except UsvError as exc:
        raise _err(name, f"vessel: {exc}") from None
    control = doc.get("control") or {}
    conditions: list[str] = []
    current = doc.get("current")
    current_ned = (0.0, 0.0)
    current_text = "none"
    if current is not None:
        speed = _number(current, "speed_m_s", name, "current")
        towards = math.radians(_number(current, "towards_deg", name, "current"))
        current_ned = (speed * math.cos(towards), speed * math.sin(towards))
        current_text = f"{speed:g} m/s towards {math.degrees(towards):g} deg"
        conditions.append(f"current {current_text}")
    wind = doc.get("wind")
    if wind is not None:
        wind = {
            "speed_m_s": _number(wind, "speed_m_s", name, "wind"),
            "from_deg": _number(wind, "from_deg", name, "wind"),
            "gust_std_m_s": _number(wind, "gust_std_m_s", name, "wind", 0.0),
            "seed": _number(wind, "seed", name, "wind", 1.0),
        }
        conditions.append(
            f"wind {wind['speed_m_s']:g} m/s from {wind['from_deg']:g} deg, "
            f"gusts {wind['gust_std_m_s']:g} m/s std"
        )
    noise = doc.get("noise")
    if noise is not None:
        noise = {
            "gps_pos_m": _number(noise, "gps_pos_m", name, "noise", 0.0),
            "gps_vel_m_s": _number(noise, "gps_vel_m_s", name, "noise", 0.0),
            "heading_deg": _number(noise, "heading_deg", name, "noise", 0.0),
            "seed": _number(noise, "seed", name, "noise", 1.0),
        }
        conditions.append(
            f"sensor noise GPS {noise['gps_pos_m']:g} m, {noise['gps_vel_m_s']:g} m/s, "
            f"heading {noise['heading_deg']:g} deg (white, per control step)"
        )
    mc_doc = doc.get("monte_carlo")
    mc = None
    if mc_doc is not None:
        runs = int(_number(mc_doc, "runs", name, "monte_carlo"))
        if runs < 1:
            raise _err(name, "monte_carlo: runs must be >= 1")
        s0 = mc_doc.get("s0", "reference")
        if s0 not in ("reference", "projection"):
            raise _err(name, "monte_carlo: s0 must be 'reference' or 'projection'")
        mc = MonteCarlo(
            runs=runs,
            seed=int(_number(mc_doc, "seed", name, "monte_carlo", 1.0)),
            s_ref_m=_number(mc_doc, "s_ref_m", name, "monte_carlo", 0.0),
            along_m=_pair(mc_doc, "along_m", name, "monte_carlo", (0.0, 0.0)),
            cross_m=_pair(mc_doc, "cross_m", name, "monte_carlo", (0.0, 0.0)),
            heading_deg=_pair(mc_doc, "heading_deg", name, "monte_carlo", (0.0, 0.0)),
            speed_m_s=_number(mc_doc, "speed_m_s", name, "monte_carlo", 0.5),
            s0=s0,
        )
        conditions.append(
            f"Monte Carlo: {runs} random starts, along {mc.along_m} m, cross {mc.cross_m} m, "
            f"heading {mc.heading_deg} deg about s = {mc.s_ref_m:g} m"
        )
    laws_doc = doc.get("laws")
    if not isinstance(laws_doc, list) or not laws_doc:
        raise _err(name, "missing field 'laws' (a list of guidance laws to compare)")
    laws = tuple(_law_entry(item, name, i) for i, item in enumerate(laws_doc))
    labels = [e.label for e in laws]
    if len(set(labels)) != len(labels):
        raise _err(name, "laws: two entries have the same label; give each a 'label'")
    for e in laws:  # fail now, not in a worker: gains and references are checked here
        e.build(mission.guidance)
    return Scenario(
        name=str(doc.get("name", FsPath(file).stem)),
        title=str(doc.get("title", "")),
        about=" ".join(str(doc.get("about", "")).split()),
        source=name,
        mission=mission,
        vessel=vessel,
        duration=_number(doc, "duration_s", name, "scenario"),
        control_dt=_number(control, "dt_s", name, "control", 0.02),
        plant_dt=_number(control, "plant_dt_s", name, "control", 0.01),
        current_ned=current_ned,
        current_text=current_text,
        wind=wind,
        noise=noise,
        monte_carlo=mc,
        laws=laws,
        conditions=tuple(conditions),
    )


def _environment(sc: Scenario) -> tuple[Any, Any]:
    """(disturbance, sensor) from sitl.environment for the single-boat scenarios."""
    if sc.wind is None and sc.noise is None:
        return None, None
    from sitl import environment as env  # the SITL's seeded models, reused as they are

    disturbance = None
    if sc.wind is not None:
        w = sc.wind
        disturbance = env.Wind(
            sc.vessel,
            w["speed_m_s"],
            math.radians(w["from_deg"]),
            w["gust_std_m_s"],
            sc.current_ned,
            int(w["seed"]),
        ).force
    sensor = None
    if sc.noise is not None:
        nz = sc.noise
        noise = env.SensorNoise(
            env.NoiseSpec(nz["gps_pos_m"], nz["gps_vel_m_s"], math.radians(nz["heading_deg"])),
            int(nz["seed"]),
        )

        def sensor(t: float, meas: tuple[float, ...]) -> tuple[float, ...]:
            x, y, psi, u, v, r = meas
            dn, de, dvn, dve, dpsi = noise.sample()
            c, s = math.cos(psi), math.sin(psi)
            vn, ve = u * c - v * s + dvn, u * s + v * c + dve  # GPS velocity over ground, NED
            psi_m = psi + dpsi
            cm, sm = math.cos(psi_m), math.sin(psi_m)
            return (x + dn, y + de, psi_m, cm * vn + sm * ve, -sm * vn + cm * ve, r)

    return disturbance, sensor


@dataclass
class EntryResult:
    """What a worker sends back for one (scenario, law): metrics and a little for the plot."""

    scenario: str
    label: str
    metrics: dict[str, np.ndarray]  # per run
    t: np.ndarray  # decimated time (s)
    x: np.ndarray  # (n_t, n_plot) decimated north (m)
    y: np.ndarray  # east (m)
    y_e: np.ndarray  # (n_t, n_plot) cross-track error (m)
    y_e_median: np.ndarray  # (n_t,) median |y_e| over runs
    y_e_max: np.ndarray  # (n_t,) max |y_e| over runs
    runs: int
    wall_s: float
    boat_steps_per_s: float


def run_entry(sc: Scenario, entry: LawEntry) -> EntryResult:
    """Simulate one column of a scenario and reduce it to metrics and plot data."""
    mission = sc.mission
    law = entry.build(mission.guidance)
    if sc.monte_carlo is not None:
        initial = sc.monte_carlo.initial(mission)
        columns = (*METRIC_COLUMNS, "x", "y")
    else:
        start = mission.initial or VesselState(
            mission.path.eval(0.0).x, mission.path.eval(0.0).y, mission.path.eval(0.0).phi, 0, 0, 0
        )
        initial = InitialStates.single(start, mission.s0)
        columns = (*METRIC_COLUMNS, "x", "y")
    disturbance, sensor = _environment(sc)
    cfg = BatchConfig(
        duration=sc.duration,
        control_dt=sc.control_dt,
        plant_dt=sc.plant_dt,
        current_ned=sc.current_ned,
        saturation_aware=entry.saturation_aware,
        end=mission.end,
        log_columns=columns,
    )
    gains: BacksteppingGains = mission.gains
    res: BatchResult = simulate_batch(
        mission.path,
        mission.speeds,
        sc.vessel,
        law,
        gains,
        initial,
        cfg,
        disturbance=disturbance,
        sensor=sensor,
        observer=entry.observer,
        governor=entry.governor,
    )
    keep = slice(None, None, PLOT_DECIMATE)
    n_plot = min(PLOT_RUNS, res.n)
    ay = np.abs(res["y_e"])
    return EntryResult(
        scenario=sc.name,
        label=entry.label,
        metrics=res.metrics(),
        t=res.t[keep],
        x=res["x"][keep, :n_plot],
        y=res["y"][keep, :n_plot],
        y_e=res["y_e"][keep, :n_plot],
        y_e_median=np.median(ay, axis=1)[keep],
        y_e_max=np.max(ay, axis=1)[keep],
        runs=res.n,
        wall_s=res.wall_s,
        boat_steps_per_s=res.boat_steps_per_s,
    )
