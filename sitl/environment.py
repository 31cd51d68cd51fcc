"""Seeded, deterministic environment of the SITL: current, wind, waves, sensor noise, actuators.

Every random effect draws from its own ``random.Random`` seeded from ``--seed`` and a fixed
per-effect salt, at fixed points of simulated time, so a run is a function of the seed and the
commands alone (not of wall-clock timing or of which telemetry streams were requested).

Conventions (NED, psi clockwise from north):

* **Current** ``SPEED@DIR``: the direction the water flows *towards* (oceanographic). It enters the
  plant as ``Plant.current_ned``: the hull state is water-relative, GPS sees ground velocity.
* **Wind** ``SPEED@DIR[,GUST]``: the direction the wind comes *from* (meteorological), speed at
  10 m. Force and moment on the hull above water, Fossen (2021) sec. 10.1, with the relative
  wind (ground-referenced wind minus the boat's ground velocity)::

        V_rw = |v_w - v_boat|,  gamma_rw = -atan2(v_rw_y, v_rw_x)            (angle of attack)
        X_w = -q c_x cos(gamma_rw) A_F,   Y_w = q c_y sin(gamma_rw) A_L,
        N_w = q c_n sin(2 gamma_rw) A_L L,   q = 0.5 rho_a V_rw^2             (Fossen 10.10-10.12)

  with the boat's own (u, v) expressed relative to the wind. Gusts are a first-order
  Gauss-Markov process on the speed (time constant ``GUST_TAU_S``), sampled every 0.1 s and
  interpolated linearly, so the force is a smooth, deterministic function of time inside RK4.
* **Waves** ``HS@DIR[,PERIOD]`` (direction waves come *from*): a mean second-order drift force
  along the wave direction, ``F_d = 0.5 rho g C_d Hs^2 L / 8`` with ``C_d = 0.1``, plus
  first-order oscillating forces and moment: a sum of ``N_WAVE_COMPONENTS`` sinusoids around the
  peak period with seeded phases, amplitudes scaled by ``rho g Hs`` and the hull size. This is a
  compact stand-in for a spectral model (Fossen ch. 10.2), enough to exercise a controller with
  drift and oscillation; it is not a seakeeping model.
* **Sensor noise** ``POS_M,VEL_M_S,HDG_DEG``: white Gaussian noise on the GPS position (north,
  east), ground velocity and heading (and yaw rate, scaled from heading), drawn once per
  autopilot tick.
* **Actuators** ``LAG_S[,RATE_PER_S]``: each normalised actuator command (throttle, steering)
  passes a first-order lag ``tau x_dot = u - x`` and a rate limit, and is saturated to [-1, 1];
  the resulting thrust is then saturated to the profile's tau limits.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from usv_companion import allocation
from usv_companion.flows import current_ned, parse_speed_dir  # noqa: F401 (sitl.cli uses env.*)
from usv_companion.vessel import VesselModel

RHO_AIR = 1.226  # air density (kg/m^3)
RHO_WATER = 1025.0  # sea water density (kg/m^3)
G = 9.81  # gravity (m/s^2)
GUST_TAU_S = 5.0  # gust Gauss-Markov time constant (s)
GUST_SAMPLE_S = 0.1  # gust process sample period (s)
WIND_CX = 0.6  # longitudinal wind coefficient, small craft (Fossen 2021, Table 10.1 ranges)
WIND_CY = 0.8  # lateral wind coefficient
WIND_CN = 0.1  # yaw wind coefficient
WAVE_DRIFT_CD = 0.1  # mean drift coefficient (-)
N_WAVE_COMPONENTS = 5  # sinusoids in the first-order wave force
WAVE_FORCE_SCALE = 0.02  # first-order force per (rho g Hs L B), a small-craft magnitude (-)

SEVERITY_CRITICAL = 2  # MAV_SEVERITY_CRITICAL
BLOWUP_TEXT = "SIM: hull blow-up, reset to rest"  # STATUSTEXT, at most 50 characters

SALT_WIND = 101
SALT_WAVES = 202
SALT_NOISE = 303


@dataclass
class GaussMarkov:
    """Seeded first-order Gauss-Markov samples on a fixed time grid, linearly interpolated.

    x_{k+1} = a x_k + sigma sqrt(1 - a^2) w_k,  a = exp(-dt / tau): stationary std ``sigma``.
    Samples are generated in order on demand, so the value at time t depends only on the seed.
    """

    sigma: float
    tau: float
    dt: float
    rng: random.Random
    _samples: list[float] = field(default_factory=lambda: [0.0])

    def value(self, t: float) -> float:
        if self.sigma <= 0.0 or t <= 0.0:
            return 0.0
        k = t / self.dt
        i = int(k)
        a = math.exp(-self.dt / self.tau)
        b = self.sigma * math.sqrt(1.0 - a * a)
        while len(self._samples) < i + 2:
            self._samples.append(a * self._samples[-1] + b * self.rng.gauss(0.0, 1.0))
        f = k - i
        return (1.0 - f) * self._samples[i] + f * self._samples[i + 1]


@dataclass
class Wind:
    """Wind force and moment on the hull (Fossen 2021, sec. 10.1)."""

    vessel: VesselModel
    speed: float  # mean wind speed (m/s)
    from_rad: float  # direction the wind comes from (rad, clockwise from north)
    gust_std: float  # gust standard deviation (m/s)
    current: tuple[float, float]  # (V_n, V_e) to turn water-relative into ground velocity
    seed: int
    _gust: GaussMarkov = field(init=False)

    def __post_init__(self) -> None:
        rng = random.Random(self.seed * 1000 + SALT_WIND)
        self._gust = GaussMarkov(self.gust_std, GUST_TAU_S, GUST_SAMPLE_S, rng)
        length = self.vessel.length_m
        self._a_frontal = (0.35 * length) * (0.15 * length)  # frontal area (m^2)
        self._a_lateral = length * (0.15 * length)  # lateral area (m^2)

    def force(self, t: float, state: tuple[float, ...]) -> tuple[float, float, float]:
        _, _, psi, u_r, v_r, _ = state
        speed = max(0.0, self.speed + self._gust.value(t))
        if speed == 0.0:
            return 0.0, 0.0, 0.0
        c, s = math.cos(psi), math.sin(psi)
        # wind velocity (towards) in body axes, and the boat's ground velocity in body axes
        towards = self.from_rad + math.pi
        wn, we = speed * math.cos(towards), speed * math.sin(towards)
        w_u, w_v = c * wn + s * we, -s * wn + c * we
        cn, ce = self.current
        u_g, v_g = u_r + c * cn + s * ce, v_r - s * cn + c * ce
        # relative wind the hull feels (air velocity minus boat velocity), body axes
        rw_u, rw_v = w_u - u_g, w_v - v_g
        v_rw2 = rw_u * rw_u + rw_v * rw_v
        # angle of attack: 0 when the wind comes from dead ahead
        gamma = math.atan2(-rw_v, -rw_u)
        q = 0.5 * RHO_AIR * v_rw2
        length = self.vessel.length_m
        x_w = -q * WIND_CX * math.cos(gamma) * self._a_frontal
        y_w = -q * WIND_CY * math.sin(gamma) * self._a_lateral
        n_w = -q * WIND_CN * math.sin(2.0 * gamma) * self._a_lateral * length
        return x_w, y_w, n_w


@dataclass
class Waves:
    """Mean drift plus first-order oscillating wave loads (see the module docstring)."""

    vessel: VesselModel
    hs: float  # significant wave height (m)
    from_rad: float  # direction the waves come from (rad)
    period: float  # peak period (s)
    seed: int

    def __post_init__(self) -> None:
        rng = random.Random(self.seed * 1000 + SALT_WAVES)
        w_p = 2.0 * math.pi / self.period
        self._omegas = [w_p * (0.7 + 0.15 * i) for i in range(N_WAVE_COMPONENTS)]
        self._phases = [
            (rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi))
            for _ in range(N_WAVE_COMPONENTS)
        ]
        length = self.vessel.length_m
        beam = 0.4 * length
        self._drift = 0.5 * RHO_WATER * G * WAVE_DRIFT_CD * self.hs**2 * length / 8.0
        self._amp = WAVE_FORCE_SCALE * RHO_WATER * G * self.hs * length * beam / N_WAVE_COMPONENTS
        self._length = length

    def force(self, t: float, state: tuple[float, ...]) -> tuple[float, float, float]:
        psi = state[2]
        towards = self.from_rad + math.pi
        rel = towards - psi  # wave propagation direction seen from the bow
        cr, sr = math.cos(rel), math.sin(rel)
        x = self._drift * cr
        y = self._drift * sr
        n = 0.0
        for w, (p_x, p_y, p_n) in zip(self._omegas, self._phases, strict=True):
            x += self._amp * cr * math.sin(w * t + p_x)
            y += self._amp * sr * math.sin(w * t + p_y)
            n += 0.1 * self._amp * self._length * math.sin(2.0 * rel) * math.sin(w * t + p_n)
        return x, y, n


def combine(
    *parts: Callable[[float, tuple[float, ...]], tuple[float, float, float]],
) -> Callable[[float, tuple[float, ...]], tuple[float, float, float]] | None:
    """One Plant.disturbance from several force models (None when there are none)."""
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]

    def total(t: float, state: tuple[float, ...]) -> tuple[float, float, float]:
        x = y = n = 0.0
        for part in parts:
            dx, dy, dn = part(t, state)
            x += dx
            y += dy
            n += dn
        return x, y, n

    return total


@dataclass(frozen=True)
class NoiseSpec:
    """Standard deviations of the sensor noise."""

    pos_m: float = 0.0  # GPS position, each of north and east (m)
    vel_m_s: float = 0.0  # ground velocity, each of north and east (m/s)
    hdg_rad: float = 0.0  # heading (rad)

    @classmethod
    def parse(cls, text: str) -> NoiseSpec:
        """``POS_M[,VEL_M_S[,HDG_DEG]]``."""
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(f"--noise: expected POS_M,VEL_M_S,HDG_DEG, got {text!r}") from None
        if not 1 <= len(vals) <= 3 or not all(math.isfinite(v) and v >= 0 for v in vals):
            raise ValueError(f"--noise: expected up to 3 values >= 0, got {text!r}")
        vals += [0.0] * (3 - len(vals))
        return cls(vals[0], vals[1], math.radians(vals[2]))


@dataclass
class SensorNoise:
    """White Gaussian measurement noise, one draw per tick, from a seeded generator."""

    spec: NoiseSpec
    seed: int
    _rng: random.Random = field(init=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed * 1000 + SALT_NOISE)

    def sample(self) -> tuple[float, float, float, float, float]:
        """(dn, de, dvn, dve, dpsi) for one measurement instant."""
        g, s = self._rng.gauss, self.spec
        return (
            g(0.0, s.pos_m) if s.pos_m else 0.0,
            g(0.0, s.pos_m) if s.pos_m else 0.0,
            g(0.0, s.vel_m_s) if s.vel_m_s else 0.0,
            g(0.0, s.vel_m_s) if s.vel_m_s else 0.0,
            g(0.0, s.hdg_rad) if s.hdg_rad else 0.0,
        )


@dataclass(frozen=True)
class ActuatorSpec:
    """First-order lag time constant (s, 0 = none) and rate limit (full scale per s, 0 = none)."""

    lag_s: float = 0.0
    rate_per_s: float = 0.0

    @classmethod
    def parse(cls, text: str) -> ActuatorSpec:
        """``LAG_S[,RATE_PER_S]``."""
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(f"--actuator: expected LAG_S[,RATE_PER_S], got {text!r}") from None
        if not 1 <= len(vals) <= 2 or not all(math.isfinite(v) and v >= 0 for v in vals):
            raise ValueError(f"--actuator: expected 1 or 2 values >= 0, got {text!r}")
        return cls(vals[0], vals[1] if len(vals) > 1 else 0.0)


@dataclass
class Actuator:
    """One normalised actuator: first-order lag, rate limit, saturation to [-1, 1].

    Discretised exactly for a held input over ``dt``: x += (1 - exp(-dt/lag)) (u - x), then the
    step is limited to ``rate * dt``.
    """

    spec: ActuatorSpec
    value: float = 0.0

    def step(self, command: float, dt: float) -> float:
        target = min(1.0, max(-1.0, command))
        if self.spec.lag_s > 0.0:
            target = self.value + (1.0 - math.exp(-dt / self.spec.lag_s)) * (target - self.value)
        if self.spec.rate_per_s > 0.0:
            max_step = self.spec.rate_per_s * dt
            target = self.value + min(max_step, max(-max_step, target - self.value))
        self.value = min(1.0, max(-1.0, target))
        return self.value


def saturate_tau(vessel: VesselModel, tau_u: float, tau_r: float) -> tuple[float, float]:
    """Clip tau to the profile's actuator limits (those that are set)."""
    if vessel.tau_u_max is not None:
        tau_u = min(tau_u, vessel.tau_u_max)
    if vessel.tau_u_min is not None:
        tau_u = max(tau_u, vessel.tau_u_min)
    if vessel.tau_r_max is not None:
        tau_r = min(vessel.tau_r_max, max(-vessel.tau_r_max, tau_r))
    return tau_u, tau_r


# --- the simulated world: plant + effects + actuators + sensors --------------------------------


@dataclass(frozen=True)
class Measurement:
    """What the vehicle's sensors report at one instant (noise included)."""

    t: float  # simulated time since boot (s)
    north: float  # m
    east: float  # m
    psi: float  # rad, wrapped to [-pi, pi)
    r: float  # rad/s
    vn: float  # ground velocity north (m/s)
    ve: float  # ground velocity east (m/s)

    @property
    def forward_speed(self) -> float:
        """Ground velocity along the heading (m/s), what Rover's speed controller uses."""
        return self.vn * math.cos(self.psi) + self.ve * math.sin(self.psi)

    @property
    def ground_speed(self) -> float:
        return math.hypot(self.vn, self.ve)


@dataclass
class World:
    """The plant of ``sitl/plant.py`` with actuators, environment and sensors around it.

    Each :meth:`step` holds the motor outputs for ``duration`` (zero-order hold), passes them
    through the actuator dynamics once, converts them to tau with the same allocation as the
    daemon (:mod:`usv_companion.allocation`), saturates to the profile's limits and integrates
    the hull with RK4 at the plant step (sub-stepped where that step would be unstable,
    :meth:`usv_companion.dynamics.Plant.step`).

    **Numerical blow-up.** Should the hull state still become non-finite (or the equations
    raise on it), the hull is put back at rest at its last finite pose (x, y, psi), simulated
    time still advances by ``duration``, ``blowups`` counts it and ``events`` gets a
    (severity, text) for the server to send as STATUSTEXT: the SITL never exits on it.
    """

    vessel: VesselModel
    plant: Any  # sitl.plant.Plant
    state: tuple[float, float, float, float, float, float]
    actuator: ActuatorSpec = field(default_factory=ActuatorSpec)
    noise: SensorNoise | None = None
    tau: tuple[float, float] = (0.0, 0.0)
    blowups: int = 0  # numerical blow-ups of the hull state (reset to rest each time)
    events: list[tuple[int, str]] = field(default_factory=list)  # (MAV_SEVERITY, text)
    _act1: Actuator = field(init=False)
    _act3: Actuator = field(init=False)

    def __post_init__(self) -> None:
        self._act1 = Actuator(self.actuator)
        self._act3 = Actuator(self.actuator)

    @property
    def t(self) -> float:
        return float(self.plant.t)

    def step(self, servo1: float, servo3: float, armed: bool, duration: float) -> None:
        """Advance ``duration`` s with servo outputs (normalised) held."""
        s1 = self._act1.step(servo1, duration)
        s3 = self._act3.step(servo3, duration)
        if not armed:
            tau_u, tau_r = 0.0, 0.0
        elif self.vessel.propulsion == "skid":
            tau = allocation.skid_tau(self.vessel, allocation.SkidOutputs(s1, s3))
            tau_u, tau_r = tau.tau_u, tau.tau_r
        elif self.vessel.propulsion == "rudder":  # (R1): the rudder's moment grows with u|u|
            tau = allocation.denormalise(self.vessel, s3, s1, u=self.state[3])
            tau_u, tau_r = tau.tau_u, tau.tau_r
        else:
            tau_u = self.vessel.full_scale_tau_u * s3
            tau_r = self.vessel.full_scale_tau_r * s1
        tau_u, tau_r = saturate_tau(self.vessel, tau_u, tau_r)
        self.tau = (tau_u, tau_r)
        before, t0 = self.state, self.plant.t
        try:
            after = self.plant.step(before, tau_u, tau_r, duration)
            finite = all(math.isfinite(c) for c in after)
        except (ArithmeticError, ValueError):  # math.cos(inf) etc. inside the equations
            finite = False
        if finite:
            self.state = after
            return
        x, y, psi = before[:3]
        self.state = (x, y, psi, 0.0, 0.0, 0.0)
        self.plant.t = t0 + duration
        self.blowups += 1
        self.events.append((SEVERITY_CRITICAL, BLOWUP_TEXT))

    def measure(self) -> Measurement:
        """Sensor readings now (one noise draw)."""
        x, y, psi, _, _, r = self.state
        vn, ve = self.plant.ground_velocity_ned(self.state)
        dn = de = dvn = dve = dpsi = 0.0
        if self.noise is not None:
            dn, de, dvn, dve, dpsi = self.noise.sample()
        psi_m = (psi + dpsi + math.pi) % (2.0 * math.pi) - math.pi
        return Measurement(self.t, x + dn, y + de, psi_m, r, vn + dvn, ve + dve)
