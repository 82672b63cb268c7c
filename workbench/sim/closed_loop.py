"""The simulated world between two controller samples, as one CasADi call.

The simulation state augments the plant with everything that evolves continuously: the
first-order actuator lags of the five torques, the driver's steer angle (piecewise linear, so
it is integrated exactly from its rate), the battery SoC, the reference model's nominal path,
and the energy integrals. One call integrates a whole sample period with fixed-step RK4 and
returns the logged signals at its end.

Reference model (docs/modelling.md): r_des = u_f delta / (L + K_us u_f^2), bounded by 0.85 mu g /
u_f; the nominal path integrates psi_ref' = r_des and moves with the car's actual speed along the
reference course psi_ref + beta_ref, beta_ref the linear bicycle's steady side slip at r_des. The
simulator anchors the nominal path to the car until the driver brakes (see
:mod:`workbench.sim.simulator`). Energies (W integrated to J): braking = sum of wheel braking
torque x wheel speed (friction and motor); recuperated = electrical power into the battery
terminals; stored = power into the cells after the battery's resistance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from models.actuators import torque_rate
from models.build import CarModel
from models.compiled import Native
from models.integration import rk4_step
from models.layout import WHEEL_LABELS, WHEEL_SPEEDS, Input, Reduced, State, runtime_layout
from models.limits import motor_torque_limit
from models.steady_state import reference_model
from workbench.sim.scenarios import MAX_PATCHES, PATCH_FIELDS

# Simulation state: the plant's State first, then the augmenting signals: the applied torques
# after the actuator lag [N m], the front wheel steer angle [rad], the battery SoC, the nominal
# path's heading [rad] and position [m], the energies since t = 0 [J] and the distance the car
# has travelled [m] (where road patches that begin at a distance start).
Sim = runtime_layout(
    "Sim",
    [
        *State.names(),
        *Input.names(),
        "delta",
        "soc",
        "psi_ref",
        "x_ref",
        "y_ref",
        "E_braking",
        "E_recuperated",
        "E_stored",
        "s_path",
    ],
)

PLANT = slice(0, State.size())
APPLIED = slice(Sim.M_fr1r, Sim.M_rb + 1)

OUTPUTS = [
    f"{q}_{w}" for q in ("Fx", "Fy", "Fz", "kappa", "alpha", "util") for w in WHEEL_LABELS
] + ["a_x", "a_y", "r_des", "beta_ref", "P_motor", "P_batt", "P_stored", "P_charge_max"]
OUTPUTS += ["motor_limit"]
# what the car's sensors measure, before noise: the IMU's specific force [m/s^2], the motor's
# speed [rad/s] and torque at its shaft [N m, > 0 braking], the battery's terminal voltage [V]
# and current [A, > 0 charging]
OUTPUTS += ["f_x", "f_y", "omega_m", "M_m", "V_batt", "I_batt"]
# the road's friction under each wheel, and the mean of the four (what one-mu models are told)
OUTPUTS += [f"mu_{w}" for w in WHEEL_LABELS] + ["mu_mean"]
ROAD_SIZE = 1 + MAX_PATCHES * len(PATCH_FIELDS)


def wheel_friction(model, s: ca.SX, road: ca.SX) -> ca.SX:
    """The friction under each wheel [4, Wheel order] from the road vector
    (:func:`workbench.sim.scenarios.road_vector`): the last patch holding the wheel centre's
    position in the road frame (and the distance travelled), else the road's mu. Evaluated
    at every RK4 stage, so a wheel meets a patch edge where it crosses it."""
    c, sn = ca.cos(s[Sim.psi]), ca.sin(s[Sim.psi])
    X = s[Sim.x] + c * model.x_pos - sn * model.y_pos
    Y = s[Sim.y] + sn * model.x_pos + c * model.y_pos
    travelled = s[Sim.s_path]
    mu = ca.repmat(road[0], 4, 1)
    for j in range(MAX_PATCHES):
        x_min, x_max, y_min, y_max, s_min, s_max, mu_j = (
            road[1 + j * len(PATCH_FIELDS) + k] for k in range(len(PATCH_FIELDS))
        )
        inside = (x_min <= X) * (x_max >= X) * (y_min <= Y) * (y_max >= Y)
        inside = inside * (travelled >= s_min) * (travelled <= s_max)
        mu = ca.if_else(inside, mu_j, mu)
    return mu


def mean_friction(mu: ca.SX) -> ca.SX:
    """The four wheels' mean friction, by pairs, so that four equal values give that value
    exactly (a uniform road gives the numbers of a scalar mu bit for bit)."""
    return 0.5 * (0.5 * (mu[0] + mu[1]) + 0.5 * (mu[2] + mu[3]))


@dataclass(frozen=True)
class ClosedLoop:
    """The closed loop's compiled Functions for one model and sample period, called natively
    (:class:`models.compiled.Native`: arrays in and out)."""

    interval: Native  # (s, M_cmd[5], delta_rate, road, tau, pin) -> (s_next, outputs at s_next)
    outputs: Native  # (s, road) -> (outputs,)


@dataclass(frozen=True)
class _Signals:
    """The closed loop's signals at state ``s`` on ``road`` (SX): the plant's derivative and
    tyre forces, each wheel's and the mean friction, the powertrain's powers [W], the
    reference yaw rate [rad/s] and side slip [rad]."""

    x: ca.SX
    M_app: ca.SX
    dx: ca.SX
    forces: Any
    mu_wheels: ca.SX
    mu: ca.SX
    omega_front: ca.SX
    P_motor: ca.SX
    battery: tuple  # (I_batt, dsoc, P_stored, P_charge_max, V_batt)
    P_braking: ca.SX
    r_des: ca.SX
    beta_ref: ca.SX


def _signals(car: CarModel, s: ca.SX, road: ca.SX) -> _Signals:
    """:class:`_Signals` of the car at the simulation state ``s`` on ``road``."""
    p = car.params.vehicle
    x, M_app, delta = s[PLANT], s[APPLIED], s[Sim.delta]
    mu_wheels = wheel_friction(car.vehicle, s, road)
    mu = mean_friction(mu_wheels)
    dx, forces = car.vehicle.plant(x, M_app, delta, mu_wheels)
    omega = x[WHEEL_SPEEDS]
    omega_front = 0.5 * (omega[0] + omega[1])
    P_motor = car.powertrain.motor_power(M_app[Input.M_rb], omega_front)
    battery = car.powertrain.battery(P_motor, s[Sim.soc])
    P_braking = ca.dot(car.vehicle.wheel_torques(M_app) * ca.tanh(omega / p.omega_eps), omega)
    # the reference moves along its own course psi_ref + beta_ref: the bicycle's steady side
    # slip at r_des, so a car that holds r_des holds the path
    r_des, beta_ref = reference_model(car.vehicle, x[State.u_f], delta, mu)
    return _Signals(x, M_app, dx, forces, mu_wheels, mu, omega_front, P_motor, tuple(battery),
                    P_braking, r_des, beta_ref)  # fmt: skip


def _outputs(car: CarModel, sig: _Signals) -> ca.SX:
    """The closed loop's outputs (:data:`OUTPUTS`, in order) from its signals."""
    x, forces, mu_wheels = sig.x, sig.forces, sig.mu_wheels
    I_batt, _, P_stored, P_charge_max, V_batt = sig.battery
    util = ca.sqrt(forces.Fx**2 + forces.Fy**2) / (mu_wheels * forces.Fz)
    f_x, f_y = car.vehicle.imu_specific_force(x[: Reduced.size()], forces)
    gear = car.params.motor.gear_ratio
    u_f, v, r = x[State.u_f], x[State.v], x[State.r]
    omega_front = sig.omega_front
    outputs = ca.vertcat(
        forces.Fx,
        forces.Fy,
        forces.Fz,
        forces.kappa,
        forces.alpha,
        util,
        sig.dx[State.u_f] - r * v,
        sig.dx[State.v] + r * u_f,
        sig.r_des,
        sig.beta_ref,
        sig.P_motor,
        sig.P_motor,  # no auxiliary loads: the battery terminals see the motor's electrical power
        P_stored,
        P_charge_max,
        # the motor's torque limit at the wheels: its speed-dependent map and, conservatively
        # (efficiency < 1), mechanical power within the battery's charge-power limit
        motor_torque_limit(omega_front, car.powertrain.regen_limit(omega_front), P_charge_max),
        f_x,
        f_y,
        gear * omega_front,
        sig.M_app[Input.M_rb] / gear,
        V_batt,
        I_batt,
        mu_wheels,
        sig.mu,
    )
    if outputs.numel() != len(OUTPUTS):
        raise AssertionError(f"{outputs.numel()} outputs for {len(OUTPUTS)} names")
    return outputs


def _augmented(car: CarModel, per_kind: bool = False) -> tuple[ca.Function, ca.Function]:
    """The closed loop's dynamics and outputs. The actuators: one lag ``tau`` for the five
    torques (the paper's reading), or with ``per_kind`` a lag ``tau[5]`` and a slope limit
    ``rate[5]`` each (:mod:`models.actuators`)."""
    s = ca.SX.sym("s", Sim.size())
    M_cmd = ca.SX.sym("M_cmd", Input.size())
    delta_rate, road = ca.SX.sym("delta_rate"), ca.SX.sym("road", ROAD_SIZE)
    tau = ca.SX.sym("tau", Input.size() if per_kind else 1)
    rate = ca.SX.sym("rate", Input.size())
    sig = _signals(car, s, road)
    _, dsoc, P_stored, _, _ = sig.battery
    u_f, v = sig.x[State.u_f], sig.x[State.v]
    speed = ca.sqrt(u_f**2 + v**2)
    course_ref = s[Sim.psi_ref] + sig.beta_ref
    ds = ca.vertcat(
        sig.dx,
        torque_rate(M_cmd, sig.M_app, tau, rate) if per_kind else (M_cmd - sig.M_app) / tau,
        delta_rate,
        dsoc,
        sig.r_des,
        speed * ca.cos(course_ref),
        speed * ca.sin(course_ref),
        sig.P_braking,
        sig.P_motor,
        P_stored,
        speed,
    )
    names = ["s", "M_cmd", "delta_rate", "road", "tau", *(["rate"] if per_kind else [])]
    dynamics = ca.Function(
        "closed_loop_per_kind" if per_kind else "closed_loop",
        [s, M_cmd, delta_rate, road, tau, *([rate] if per_kind else [])],
        [ds],
        names,
        ["ds"],
    )
    outputs = _outputs(car, sig)
    out = ca.Function("closed_loop_outputs", [s, road], [outputs], ["s", "road"], ["outputs"])
    return dynamics, out


def interval_function(car: CarModel, sample_time: float, plant_step: float) -> ca.Function:
    """``closed_loop_interval(s, M_cmd, delta_rate, road, tau, pin) -> (s_next, outputs)``: one
    sample period as ``round(sample_time / plant_step)`` RK4 steps (MX over one SX step:
    generates). ``pin`` = 1 puts the nominal path on the car at the interval's end (before the
    driver brakes, :mod:`workbench.sim.simulator`): x_ref, y_ref = x, y and the course matched,
    psi_ref + beta_ref = psi + beta; so the step's own results are the loop's (an FMU of it,
    its state inside, needs nothing done to that state from outside)."""
    substeps = substeps_of(sample_time, plant_step, "the controller period", "plant steps")
    dynamics, outputs = _augmented(car)
    step = rk4_step(dynamics, sample_time / substeps, substeps=1)
    s = ca.MX.sym("s", Sim.size())
    M_cmd = ca.MX.sym("M_cmd", Input.size())
    delta_rate, road, tau = ca.MX.sym("delta_rate"), ca.MX.sym("road", ROAD_SIZE), ca.MX.sym("tau")
    pin = ca.MX.sym("pin")
    sk = s
    for _ in range(substeps):
        sk = step(sk, M_cmd, delta_rate, road, tau)
    sk, out = pinned(sk, outputs(sk, road), pin)
    return ca.Function(
        "closed_loop_interval",
        [s, M_cmd, delta_rate, road, tau, pin],
        [sk, out],
        ["s", "M_cmd", "delta_rate", "road", "tau", "pin"],
        ["s_next", "outputs"],
    )


def substeps_of(period: float, step: float, what: str, steps: str) -> int:
    """``period`` as a whole number of ``step`` [s]; a ValueError naming ``what`` and the
    ``steps`` otherwise."""
    n = round(period / step)
    if n < 1 or abs(n * step - period) > 1e-9 * period:
        raise ValueError(f"{what} {period} s must be a whole number of {steps} of {step} s")
    return n


def pinned(sk: ca.MX, out: ca.MX, pin: ca.MX) -> tuple[ca.MX, ca.MX]:
    """The state at an interval's end with the nominal path put on the car where ``pin`` = 1
    (x_ref, y_ref = x, y and the course matched, psi_ref + beta_ref = psi + beta), and its
    outputs."""
    course = sk[Sim.psi] + ca.atan2(sk[Sim.v], sk[Sim.u_f])
    on_car = ca.vertcat(course - out[OUTPUTS.index("beta_ref")], sk[Sim.x], sk[Sim.y])
    # psi_ref, x_ref, y_ref are consecutive in Sim
    reference = ca.if_else(pin > 0.5, on_car, sk[Sim.psi_ref : Sim.y_ref + 1])
    return ca.vertcat(sk[: Sim.psi_ref], reference, sk[Sim.y_ref + 1 :]), out


def per_kind_functions(car: CarModel) -> tuple[ca.Function, ca.Function]:
    """The closed loop's dynamics ``(s, M_cmd, delta_rate, road, tau[5], rate[5]) -> ds`` with
    each actuator's own lag and slope limit, and its outputs ``(s, road) -> outputs``."""
    return _augmented(car, per_kind=True)


def closed_loop_outputs(car: CarModel) -> ca.Function:
    """``closed_loop_outputs(s, road) -> outputs``: the signals (:data:`OUTPUTS`) at a state."""
    return _augmented(car)[1]


def closed_loop(car: CarModel, sample_time: float, plant_step: float) -> ClosedLoop:
    """The compiled sample-period integrator and the outputs at a state."""
    interval = interval_function(car, sample_time, plant_step)
    return ClosedLoop(Native(interval), Native(closed_loop_outputs(car)))
