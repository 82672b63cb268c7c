"""The Vehicle State Estimator (paper Figure 5; Leenen et al. 2010): an extended Kalman filter on
the shared reduced model that also estimates the road friction.

State x = [u_f, v, r, phi, dphi, mu]. Prediction: the reduced model (:mod:`models.reduced`,
quasi-static wheels) over one sample with RK4, the slips held at the quasi-static slips of the
estimated applied torques; mu is a random walk. Measurements (:data:`MEASUREMENTS`): the IMU's
specific force f_x, f_y from the same tyre-force sums as the plant
(:meth:`models.vehicle.VehicleModel.imu_specific_force`), the yaw rate, and the four wheel
speeds through the quasi-static slips, omega_i = (u_wi + kappa_i |u_wi|) / R. Jacobians by
CasADi AD; one SX Function per filter step (predict + update), the code ``workbench codegen
vse`` generates.

Inputs: the torques are the ECU's own commands passed through a first-order model of the
actuators (``actuator_tau_s``; the interval average for the prediction, the value at the
measurement instant for the measurement model), the steer angle is the measured one.

**Latency.** The filter runs ``latency`` samples behind: at sample k it updates with the
measurements taken at m = k - latency (each sensor's reading of instant m has arrived by then,
so every measurement is applied at the time it was taken), and the estimate handed on is the
posterior predicted forward over the intervals m..k-1 with the inputs known for them.

**Friction.** With B = K / (C D) and D = mu Fz the tyre's initial slope does not depend on mu:
while the tyres work in their linear range the measurements carry no information on mu, the
estimate stays at its prior (or its last value) and its variance grows with the random walk.
mu becomes observable only where the tyres work towards their peak: steady cornering at a good
part of the friction, braking slips of a percent or more. Which of those a run provides depends
on the controller and on what it believes: an estimate is only as good as the excitation.

**Gating.** Each measurement's innovation is compared with its predicted spread
sqrt(S_ii); beyond ``gate`` it is rejected (counted): a locked or nearly locked wheel leaves the
quasi-static wheel model, whose predicted speed is then far off.

Measurements are processed one at a time (R is diagonal, so this equals the batch update) with
the Joseph form, which keeps P symmetric positive definite; no matrix inverse is generated.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import casadi as ca
import numpy as np
from pydantic import Field

from controllers.base import Tuning
from controllers.deployment import Deployment, Port
from models.build import CarModel
from models.compiled import compiled
from models.integration import rk4_step
from models.layout import Input, Reduced
from models.smooth import smooth_abs

ESTIMATED = (*Reduced.names(), "mu")
MEASUREMENTS = ("a_x", "a_y", "r", "omega_1r", "omega_1l", "omega_2r", "omega_2l")
NX, NY = len(ESTIMATED), len(MEASUREMENTS)


class VSETuning(Tuning):
    """Noise model and priors of the filter; fixed once (not tuned per scenario).

    ``q``: process noise spectral densities of [u_f, v, r, phi, dphi, mu] (units^2 / s; the
    discrete covariance is q * sample_time): what the quasi-static reduced model misses of the
    plant (actuator dynamics, wheel dynamics, roll) and, for mu, how fast the road may change.
    ``r``: measurement noise 1-sigma of [f_x, f_y, r, wheel speed]: the sensors' noise, their
    bias and quantisation, and the model's error in predicting them.
    """

    # ASSUMED: per 10 ms about 1 cm/s of u_f, 0.5 cm/s of v, 0.002 rad/s of r, 1e-4 rad of
    # roll, 0.005 rad/s of roll rate; mu may move 0.1 in a second (a change of road).
    q: tuple[float, float, float, float, float, float] = (1e-2, 2.5e-3, 4e-4, 1e-6, 2.5e-3, 1e-2)
    # ASSUMED: sensor noise and bias of models/params/sensors.yaml plus the model's error
    r: tuple[float, float, float, float] = (0.15, 0.15, 0.005, 0.1)
    gate: float = Field(default=4.0, gt=0.0)  # reject |innovation| > gate sqrt(S_ii)
    mu_prior: float = Field(default=0.5, gt=0.0, le=1.5)  # ASSUMED: between ice and dry
    mu_prior_std: float = Field(default=0.3, gt=0.0)
    mu_min: float = Field(default=0.05, gt=0.0)
    mu_max: float = Field(default=1.5, gt=0.0)
    # initial 1-sigma of [u_f, v, r, phi, dphi]: u_f comes from the wheel speeds
    z0_std: tuple[float, float, float, float, float] = (0.3, 0.2, 0.01, 0.005, 0.01)
    # ASSUMED: the ECU's model of its actuators, the simulator's default lag
    actuator_tau_s: float = Field(default=0.1, gt=0.0)


@dataclass(frozen=True)
class VSEFunctions:
    """The filter's model and its step (SX Functions)."""

    predict: ca.Function  # (x[6], u[5], delta) -> x after one sample
    measure: ca.Function  # (x[6], u[5], delta) -> y[7]
    step: ca.Function  # see :func:`vse_functions`


def vse_functions(car: CarModel, tuning: VSETuning, sample_time: float, latency: int):
    """The EKF's predict, measure and step Functions for ``latency`` samples of delay.

    ``vse_step(x, P, u_interval, u_point, delta, y, available, q, r, u_ahead, delta_ahead)``
    -> ``(x_post, P_post, x_now, nis, used, rejected)``: predict the posterior of the previous
    measurement instant over one interval (estimated applied torques ``u_interval``, steer
    ``delta``), update with ``y`` (``available`` 0/1 per row; ``u_point`` the torques at the
    instant), then predict ``x_now`` over the ``latency`` intervals to the present
    (``u_ahead`` 5 x latency, ``delta_ahead``).
    """
    p = car.params.vehicle
    x, u, delta = ca.SX.sym("x", NX), ca.SX.sym("u", Input.size()), ca.SX.sym("delta")
    z, mu = x[: Reduced.size()], x[Reduced.size()]
    kappa = car.reduced.slips(z, u, delta, mu)
    z_next = rk4_step(car.reduced.from_slips, sample_time)(z, kappa, delta, mu)
    predict = ca.Function(
        "vse_predict", [x, u, delta], [ca.vertcat(z_next, mu)], ["x", "u", "delta"], ["x_next"]
    )
    forces = car.vehicle.tyre_forces(z, kappa, delta, mu)
    f_x, f_y = car.vehicle.imu_specific_force(z, forces)
    u_w = car.vehicle.wheel_centre_speeds(z, delta)
    omega = (u_w + kappa * smooth_abs(u_w, p.v_eps)) / p.R
    y_model = ca.vertcat(f_x, f_y, z[Reduced.r], omega)
    measure = ca.Function("vse_measure", [x, u, delta], [y_model], ["x", "u", "delta"], ["y"])
    jac_f = ca.Function("vse_F", [x, u, delta], [ca.jacobian(predict(x, u, delta), x)])
    jac_h = ca.Function("vse_H", [x, u, delta], [ca.jacobian(y_model, x)])

    xs, P = ca.SX.sym("x", NX), ca.SX.sym("P", NX, NX)
    u_int, u_pt = ca.SX.sym("u_interval", Input.size()), ca.SX.sym("u_point", Input.size())
    y, avail = ca.SX.sym("y", NY), ca.SX.sym("available", NY)
    q, r_std = ca.SX.sym("q", NX), ca.SX.sym("r", NY)
    u_ahead = ca.SX.sym("u_ahead", Input.size(), latency)
    d_ahead = ca.SX.sym("delta_ahead", latency)

    xp = predict(xs, u_int, delta)
    F = jac_f(xs, u_int, delta)
    Pp = F @ P @ F.T + ca.diag(q) * sample_time
    y_pred = measure(xp, u_pt, delta)
    H = jac_h(xp, u_pt, delta)
    innovation = y - y_pred
    R2 = r_std**2
    # gate on the innovation's predicted spread before any update
    spread = ca.sum2((H @ Pp) * H) + R2
    accept = avail * (innovation**2 < tuning.gate**2 * spread)
    x_post, P_post, nis = xp, Pp, ca.SX(0)
    for i in range(NY):
        h_i = H[i, :]
        e_i = innovation[i] - h_i @ (x_post - xp)  # the linearised innovation after rows < i
        s_i = h_i @ P_post @ h_i.T + R2[i]
        k_i = accept[i] * (P_post @ h_i.T) / s_i
        x_post = x_post + k_i * e_i
        I_KH = ca.SX.eye(NX) - k_i @ h_i
        P_post = I_KH @ P_post @ I_KH.T + R2[i] * (k_i @ k_i.T)
        nis = nis + accept[i] * e_i**2 / s_i
    mu_post = ca.fmin(ca.fmax(x_post[NX - 1], tuning.mu_min), tuning.mu_max)
    x_post = ca.vertcat(x_post[: NX - 1], mu_post)
    P_post = 0.5 * (P_post + P_post.T)
    x_now = x_post
    for j in range(latency):
        x_now = predict(x_now, u_ahead[:, j], d_ahead[j])
    names_in = ["x", "P", "u_interval", "u_point", "delta", "y", "available", "q", "r"]
    names_in += ["u_ahead", "delta_ahead"]
    step = ca.Function(
        "vse_step",
        [xs, P, u_int, u_pt, delta, y, avail, q, r_std, u_ahead, d_ahead],
        [x_post, P_post, x_now, nis, ca.sum1(accept), ca.sum1(avail) - ca.sum1(accept)],
        names_in,
        ["x_post", "P_post", "x_now", "nis", "used", "rejected"],
    )
    return VSEFunctions(predict, measure, step)


@dataclass(frozen=True)
class Estimate:
    """The filter's output at one sample."""

    x: np.ndarray  # [u_f, v, r, phi, dphi, mu] now (predicted over the latency)
    std: np.ndarray  # 1-sigma of the posterior at the measurement instant
    nis: float  # normalised innovation squared of the update (NaN: no update)
    used: int  # measurement rows applied
    rejected: int  # measurement rows the gate rejected
    x_post: np.ndarray  # posterior at the measurement instant (what NEES is taken of)
    P_post: np.ndarray


class VSE:
    """The EKF as a plain object: ``reset`` with the first wheel-speed reading, then ``step``
    once per sample with the measurements of ``latency`` samples ago and the ECU's previous
    command.

    ``mu_known``: the friction the car is told (road truth or a believed value); then the mu
    state is pinned to it (zero variance, no random walk) and only z is estimated.
    """

    def __init__(self, car: CarModel, tuning: VSETuning, sample_time: float, latency: int):
        self.car, self.tuning, self.sample_time, self.latency = car, tuning, sample_time, latency
        self.functions = vse_functions(car, tuning, sample_time, latency)
        self._step = compiled(self.functions.step)
        self.lag = 1.0 - np.exp(-sample_time / tuning.actuator_tau_s)
        self.r_rows = np.r_[tuning.r[:3], np.full(4, tuning.r[3])]

    def reset(self, u_f: float, delta: float, mu_known: float | None = None) -> None:
        """Start from straight running at ``u_f`` [m/s], free rolling, the prior friction."""
        t = self.tuning
        mu0 = t.mu_prior if mu_known is None else mu_known
        self.x = np.r_[u_f, 0.0, 0.0, 0.0, 0.0, mu0]
        std = np.r_[t.z0_std, 0.0 if mu_known is not None else t.mu_prior_std]
        self.P = np.diag(std**2)
        self.q = np.array(t.q, dtype=float)
        if mu_known is not None:
            self.q[-1] = 0.0
        self.u_applied = np.zeros(Input.size())  # the actuator model's state
        # per interval j (newest last): (average applied torque, torque at its start, steer)
        self.history: deque[tuple[np.ndarray, np.ndarray, float]] = deque(maxlen=self.latency + 1)
        self.steps = 0
        self.x_now = self.x.copy()

    def step(
        self,
        y: np.ndarray,
        available: np.ndarray,
        delta_m: float,
        delta_now: float,
        u_cmd_prev: np.ndarray,
    ) -> Estimate:
        """One sample: ``y``/``available`` taken ``latency`` samples ago at steer ``delta_m``,
        the newest steer reading ``delta_now``, and the command applied since the last sample
        (zeros at the first)."""
        u0 = self.u_applied
        # the first-order lag over one interval: its average and its end value
        average = u_cmd_prev + (u0 - u_cmd_prev) * self.lag * self.tuning.actuator_tau_s / (
            self.sample_time
        )
        self.history.append((average, u0.copy(), delta_now))
        self.u_applied = u0 + self.lag * (u_cmd_prev - u0)
        self.steps += 1
        if self.steps <= self.latency:  # nothing measured yet: the prior, held
            return Estimate(self.x.copy(), np.sqrt(np.diag(self.P)), np.nan, 0, 0,
                            self.x.copy(), self.P.copy())  # fmt: skip
        u_interval, _, _ = self.history[0]
        u_point = self.history[1][1] if self.latency else self.u_applied
        ahead = list(self.history)[1:]
        u_ahead = np.array([a for a, _, _ in ahead]).reshape(-1, Input.size()).T
        d_ahead = np.array([d for _, _, d in ahead])
        mask = np.where(np.isfinite(y), available, 0.0)
        out = self._step(self.x, self.P, u_interval, u_point, delta_m, np.nan_to_num(y), mask,
                         self.q, self.r_rows, u_ahead, d_ahead)  # fmt: skip
        x_post, P_post, x_now, nis, used, rejected = (np.asarray(v) for v in out)
        self.x, self.P = x_post.ravel(), P_post
        self.x_now = x_now.ravel()
        used_rows = int(used.item())
        return Estimate(
            self.x_now.copy(),
            np.sqrt(np.maximum(np.diag(self.P), 0.0)),
            nis.item() if used_rows else np.nan,
            used_rows,
            int(rejected.item()),
            self.x.copy(),
            self.P.copy(),
        )

    def deployment(self) -> Deployment:
        """The filter step for code generation."""
        torque = "N m, " + ", ".join(Input.names())
        state = "m/s, m/s, rad/s, rad, rad/s, -: " + ", ".join(ESTIMATED)
        inputs = (
            Port("x", state, "posterior at the previous measurement instant"),
            Port("P", "SI", "its covariance, 6 x 6 column-major"),
            Port("u_interval", torque, "estimated applied torques, average over the interval"),
            Port("u_point", torque, "estimated applied torques at the measurement instant"),
            Port("delta", "rad", "measured front wheel steer angle at the measurement instant"),
            Port("y", "m/s^2, m/s^2, rad/s, rad/s x4", "f_x, f_y, r, omega_1r ... omega_2l"),
            Port("available", "-", "1 where y holds a new measurement, else 0"),
            Port("q", "SI^2/s", "process noise spectral densities of x"),
            Port("r", "units of y", "measurement noise 1-sigma per row of y"),
            Port("u_ahead", torque, f"applied torques of the {self.latency} intervals to now"),
            Port("delta_ahead", "rad", "steer angles of those intervals"),
        )
        outputs = (
            Port("x_post", state, "posterior at the measurement instant; feed back as x"),
            Port("P_post", "SI", "its covariance; feed back as P"),
            Port("x_now", state, "estimate predicted to the present sample"),
            Port("nis", "-", "normalised innovation squared of the rows used"),
            Port("used", "-", "measurement rows used"),
            Port("rejected", "-", "rows the innovation gate rejected"),
        )
        return Deployment(
            "vse",
            self.functions.step,
            inputs,
            outputs,
            "Vehicle State Estimator: EKF on the reduced model with a friction state, "
            f"measurements applied at their own instants ({self.latency} samples of latency), "
            "innovation gate, Joseph-form sequential update",
            tolerance=1e-9,
            memory={"x_post": "x", "P_post": "P"},
        )
