"""Logs for the identification tests: the SITL's world (sitl.environment.World, the project's
plant with its actuators and sensors) driven by the identification programme, in process."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sitl import environment as env
from sitl.plant import Plant
from usv_companion import allocation
from usv_companion.manoeuvres import Manoeuvre, Programme, default_programme
from usv_companion.vessel import OTTER, VesselModel

# +-30 % on every parameter, signs mixed, m22 > m11 kept (the identification never sees these)
OTTER_PERTURBATION = {
    "m11": 1.3,
    "m22": 0.7,
    "m33": 1.3,
    "d11": 0.7,
    "d22": 1.3,
    "d33": 0.7,
    "thrust_fwd_max_n": 1.3,
    "thrust_rev_max_n": 0.7,
    "thruster_y_m": 1.3,
}


def perturbed_otter(factors: dict[str, float] = OTTER_PERTURBATION) -> VesselModel:
    """The Otter with each parameter multiplied by its factor, limits following the thrust."""
    v = replace(OTTER, **{k: getattr(OTTER, k) * f for k, f in factors.items()})
    f_fwd, f_rev, y = v.thrust_fwd_max_n, v.thrust_rev_max_n, v.thruster_y_m
    return replace(
        v,
        name="otter-perturbed",
        full_scale_tau_u=2 * f_fwd,
        full_scale_tau_r=2 * f_fwd * y,
        tau_u_max=2 * f_fwd,
        tau_u_min=-2 * f_rev,
        tau_r_max=(f_fwd + f_rev) * y,
    )


def make_world(
    vessel: VesselModel, lag_s: float = 0.0, noise: env.NoiseSpec | None = None, seed: int = 1
) -> env.World:
    plant = Plant(vessel, dt=0.01)
    sensor = env.SensorNoise(noise, seed) if noise is not None else None
    return env.World(
        vessel,
        plant,
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        actuator=env.ActuatorSpec(lag_s),
        noise=sensor,
    )


def servo_outputs(
    vessel: VesselModel, throttle: float, steering: float, asym: float | None = None
) -> tuple[float, float]:
    """What the autopilot's motors library sends (sitl/autopilot.py ``_motors``): skid-mixed
    with MOT_THST_ASYM ``asym`` (default: as the profile implies)."""
    if vessel.propulsion == "skid":
        asym = allocation.thrust_asymmetry(vessel) if asym is None else asym
        mix = allocation.skid_mix(throttle, steering, asym)
        return mix.left, mix.right
    return steering, throttle


def fly(
    world: env.World,
    programme: Programme,
    dt: float = 0.1,
    duration_s: float | None = None,
    asym: float | None = None,
) -> dict[str, np.ndarray]:
    """Run the programme at ``dt`` and log it as the run log does (columns by name)."""
    rows: list[tuple[float, ...]] = []
    t = 0.0
    end = duration_s if duration_s is not None else programme.duration_s
    while t < end - 1e-9:
        m = world.measure()
        cmd = programme.command(t, m.psi)
        if cmd is None:
            break
        thr, steer = cmd
        c, s = math.cos(m.psi), math.sin(m.psi)
        u, v = m.vn * c + m.ve * s, -m.vn * s + m.ve * c
        s1, s3 = servo_outputs(world.vessel, thr, steer, asym)
        world.step(s1, s3, True, dt)
        rows.append((t, m.north, m.east, m.psi, u, v, m.r, *world.tau, thr, steer))
        t += dt
    arr = np.array(rows)
    names = ("t", "x", "y", "psi", "u", "v", "r", "tau_u", "tau_r", "throttle", "steering")
    return {n: arr[:, i] for i, n in enumerate(names)}


def zigzag_track(
    vessel: VesselModel, lag_s: float, duration_s: float = 60.0, asym: float | None = None
) -> np.ndarray:
    """A 20/20 zig-zag at throttle 0.8 from rest, noise-free: (x, y) at 10 Hz, shape (n, 2).

    ``asym``: the autopilot's MOT_THST_ASYM (the same autopilot flies truth and model)."""
    prog = Programme((Manoeuvre("zig-zag 20/20", "zigzag", duration_s, 0.8, 0.6, 20.0),))
    log = fly(make_world(vessel, lag_s), prog, duration_s=duration_s, asym=asym)
    return np.column_stack([log["x"], log["y"]])


def programme(scale: float = 1.0) -> Programme:
    return Programme(default_programme(scale))


def two_speed_programme() -> Programme:
    """Turns at two speeds (throttle 0.3 and 1.0): what determines how the rudder's moment
    grows with the speed (the default programme turns at throttle 0.6-0.7 only)."""
    return Programme(
        (
            Manoeuvre("speed 0.3", "hold", 15, 0.3),
            Manoeuvre("speed 1.0", "hold", 15, 1.0),
            Manoeuvre("astern", "hold", 10, -0.6),
            Manoeuvre("zig-zag 20/20 fast", "zigzag", 25, 1.0, 0.6, 20.0),
            Manoeuvre("circle starboard slow", "circle", 20, 0.3, 0.8),
            Manoeuvre("circle port fast", "circle", 20, 1.0, -0.8),
            Manoeuvre("zig-zag 20/20 slow", "zigzag", 25, 0.3, 0.6, 20.0),
            Manoeuvre("circle starboard fast", "circle", 15, 1.0, 0.8),
            Manoeuvre("circle port slow", "circle", 15, 0.3, -0.8),
            Manoeuvre("stop", "hold", 7, 0.0),
        )
    )


# --- a rudder boat with quadratic damping, integrated by dynamics.Plant -------------------------

# directionally stable at its top speed (~1.6 m/s): the linear sway-yaw system has
# (d22/m22)(d33/m33) > (m11/m22) u (m22 - m11) u / m33
RUDDER_TRUTH = {
    "m11": 60.0,
    "m22": 80.0,
    "m33": 25.0,
    "d11": 25.0,
    "d22": 90.0,
    "d33": 40.0,
    "d11q": 8.0,
    "d22q": 40.0,
    "d33q": 6.0,
    "F_fwd": 60.0,
    "F_rev": 30.0,
    "c_r": 6.0,
    "T_a": 0.25,
}


def fly_rudder(
    truth: dict[str, float] = RUDDER_TRUTH,
    dt: float = 0.1,
    scale: float = 1.0,
    noise_vel: float = 0.01,
    seed: int = 3,
    prog: Programme | None = None,
) -> dict[str, np.ndarray]:
    """The programme (default: :func:`programme`) on a rudder boat: tau_r = c_r sign(u)|u|^n_r
    steering (n_r from ``truth``, default 2: c_r u|u|), quadratic damping through the plant's
    disturbance hook, the lag by sitl.environment.Actuator, noise on u, v."""
    p = truth
    n_r = float(p.get("n_r", 2.0))
    hull = VesselModel(
        "rudder-truth",
        p["m11"],
        p["m22"],
        p["m33"],
        p["d11"],
        p["d22"],
        p["d33"],
        propulsion="steer-throttle",
    )

    def quad(_t: float, st: tuple[float, ...]) -> tuple[float, float, float]:
        _, _, _, u, v, r = st
        return (-p["d11q"] * u * abs(u), -p["d22q"] * v * abs(v), -p["d33q"] * r * abs(r))

    plant = Plant(hull, dt=0.01, disturbance=quad)
    act_t, act_s = (
        env.Actuator(env.ActuatorSpec(p["T_a"])),
        env.Actuator(env.ActuatorSpec(p["T_a"])),
    )
    rng = np.random.default_rng(seed)
    prog = prog or programme(scale)
    state = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rows = []
    t = 0.0
    while True:
        cmd = prog.command(t, state[2])
        if cmd is None:
            break
        thr, steer = cmd
        a_t, a_s = act_t.step(thr, dt), act_s.step(steer, dt)
        tau_u = a_t * (p["F_fwd"] if a_t >= 0 else p["F_rev"])
        u = state[3]
        # the moment depends on u: hold it over the step at its start (the boat's 100 Hz
        # integration keeps it nearly exact at dt = 0.1 s with 10 sub-steps)
        x0 = state
        for _ in range(10):
            tau_r = p["c_r"] * math.copysign(abs(x0[3]) ** n_r, x0[3]) * a_s
            x0 = plant.step(x0, tau_u, tau_r, dt / 10)
        nu, nv = rng.normal(0.0, noise_vel, 2)
        rows.append((t, *state[:3], state[3] + nu, state[4] + nv, state[5], thr, steer))
        del u
        state = x0
        t += dt
    arr = np.array(rows)
    names = ("t", "x", "y", "psi", "u", "v", "r", "throttle", "steering")
    return {n: arr[:, i] for i, n in enumerate(names)}
