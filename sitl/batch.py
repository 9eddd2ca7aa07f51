"""The in-process closed loop: truth plant, sensors and the vehicle's control pipeline.

The same timing as the SITL process: at every tick t_k the sensors sample the plant;
the pipeline turns that sample into the command for t_{k+1} (one sample of computation
delay); meanwhile the plant runs [t_k, t_{k+1}] under the command computed one tick
earlier, held (zero-order hold). The vehicle starts hovering at rest at the trajectory's
first point (the thesis's runs), its rotors at the true hover speed, and flies the
trajectory and then ``settle_s`` of hover at its end. The plant side is ``world.py``,
shared with the sitl server.

The controller sees only the sensors and its own model; mass and inertia errors are
made in the *plant* (``mass_scale``, ``inertia_scale``), the model keeps the nominal
values. Control counts as lost (``completed`` False) when the position error exceeds
``LOST_ERROR_M``, a state turns NaN, or the vehicle hits the ground.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass

import numpy as np

from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import make_controller
from flightstack.estimation.direct import state_from_measurement
from flightstack.estimation.noise import SensorNoise
from flightstack.link.hil import WireCodec
from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory
from sitl.environment import Environment
from sitl.world import World

LOST_ERROR_M = 5.0
"""position error beyond which control counts as lost [m]"""


@dataclass(frozen=True)
class RunResult:
    time_s: np.ndarray
    """(N,) tick times [s]"""
    pos_m: np.ndarray
    """(N, 3) true position, world ENU"""
    ref_pos_m: np.ndarray
    """(N, 3) reference position, world ENU"""
    rotor_speed_rad_s: np.ndarray
    """(N, 4) true rotor speeds"""
    rotor_cmd_rad_s: np.ndarray
    """(N, 4) rotor speed commands held from each tick"""
    tilt_deg: np.ndarray
    """(N,) true tilt of body z from world z"""
    quat: np.ndarray
    """(N, 4) true attitude quaternion (w, x, y, z), body FLU -> world ENU"""
    saturated: np.ndarray
    """(N,) bool: the mixer clamped or scaled the command held from each tick"""
    step_us: np.ndarray
    """(N,) wall time of each control tick (estimate, predict, reference, control, mixer) [us]"""
    wall_s: float
    """wall time of the whole run [s]"""
    completed: bool
    reason: str
    """why the run stopped early, '' when it did not"""

    def summary(self) -> dict:
        err = self.pos_m - self.ref_pos_m
        norm = np.linalg.norm(err, axis=1)
        finite = np.all(np.isfinite(err))
        flown = self.time_s[-1] if len(self.time_s) else 0.0
        return {
            "rmse_m": float(np.sqrt(np.mean(norm**2))) if finite else math.nan,
            "rmse_axis_m": [float(np.sqrt(np.mean(err[:, i] ** 2))) for i in range(3)] if finite else [math.nan] * 3,
            "max_error_m": float(norm.max()) if finite else math.nan,
            "max_error_axis_m": [float(np.abs(err[:, i]).max()) for i in range(3)] if finite else [math.nan] * 3,
            "final_error_m": float(norm[-1]) if finite else math.nan,
            "saturation_fraction": float(np.mean(self.saturated)),
            "peak_tilt_deg": float(np.max(self.tilt_deg)),
            "peak_rotor_speed_rad_s": float(np.max(self.rotor_speed_rad_s)),
            "completed": self.completed,
            "reason": self.reason,
            "flown_s": float(flown),
            "real_time_factor": float(flown / self.wall_s) if self.wall_s > 0 else math.nan,
            "step_us_median": float(np.median(self.step_us)),
            "step_us_p99": float(np.percentile(self.step_us, 99)),
        }


def check_delay(delay_samples: int) -> None:
    if not (isinstance(delay_samples, int) and delay_samples >= 0):
        raise ValueError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")


def vehicle_following(controller: str, trajectory: Trajectory, model: VehicleParams, *, rate_hz: float,
                      delay_compensation: bool, settle_s: float, weights: dict | None):
    """(controller, pipeline) of a closed-loop flight: the controller named ``controller`` designed for ``model``
    at ``rate_hz`` (``weights``: make_controller's keywords), its pipeline following ``trajectory`` and ``settle_s``
    of hover after it."""
    ctrl = make_controller(controller, model, rate_hz, **(weights or {}))
    return ctrl, ControlPipeline.following(ctrl, trajectory, delay_compensation=delay_compensation,
                                           tail_s=settle_s + 1.0)


def world_at_start(model: VehicleParams, trajectory: Trajectory, **plant) -> World:
    """The truth plant and sensors (``World``, ``plant`` its keywords) hovering at the trajectory's first point."""
    start = trajectory.sample(0.0)
    return World(model, start.pos, float(start.yaw), **plant)


def ticks(trajectory: Trajectory, settle_s: float, period_usec: int) -> int:
    """How many ticks a flight of ``trajectory`` and ``settle_s`` of hover has."""
    return math.ceil((trajectory.duration + settle_s) * 1e6 / period_usec) + 1


def run_closed_loop(
    controller: str,
    trajectory: Trajectory,
    params: VehicleParams | None = None,
    *,
    rate_hz: float = 250.0,
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    thrust_scale: float = 1.0,
    rotor_time_scale: float = 1.0,
    env: Environment | None = None,
    noise: SensorNoise | None = None,
    delay_compensation: bool = True,
    delay_samples: int = 1,
    seed: int | np.random.SeedSequence = 0,
    settle_s: float = 3.0,
    weights: dict | None = None,
    through_link: bool = False,
) -> RunResult:
    """Fly ``trajectory`` with the controller named ``controller`` (see ``registry``).

    The plant's errors and wind (``mass_scale`` ... ``env``) and ``seed`` are ``World``'s. ``delay_samples``: the
    command computed from the sample at t_k takes effect at t_{k + delay_samples} (1, the default, is the loop's
    one sample of computation delay, which the delay compensation predicts over; 0 applies it at once, as a
    continuous-time design assumes; until the first command arrives the actuators hold the hover trim).

    ``through_link``: pass every sample and command through the MAVLink HIL messages
    (encoded and decoded, no sockets), as the two-process stack does."""
    check_delay(delay_samples)
    model = params if params is not None else VehicleParams()
    _, pipeline = vehicle_following(controller, trajectory, model, rate_hz=rate_hz,
                                    delay_compensation=delay_compensation, settle_s=settle_s, weights=weights)
    world = world_at_start(model, trajectory, mass_scale=mass_scale, inertia_scale=inertia_scale,
                           thrust_scale=thrust_scale, rotor_time_scale=rotor_time_scale, env=env, noise=noise, seed=seed)
    pending = collections.deque([world.held] * max(delay_samples - 1, 0))
    """the commands to hold over the coming periods after the next one, oldest first (the hover trim until the
    first answers take effect): each tick appends its answer and holds the oldest from the next period on"""
    plant = world.plant
    link = WireCodec(model.omega_max_rad_s, world.noise) if through_link else None

    period_us = pipeline.period_usec
    n = ticks(trajectory, settle_s, period_us)
    t = np.zeros(n)
    pos, ref, rotor, rcmd, quat = (np.full((n, k), np.nan) for k in (3, 3, 4, 4, 4))
    tilt, sat, step_us = np.zeros(n), np.zeros(n, bool), np.zeros(n)
    completed, reason, k = True, "", 0
    wall0 = time.perf_counter()
    for k in range(n):
        t[k] = plant.time_s
        pos[k], rotor[k] = plant.pos, plant.rotor_speed
        ref[k] = pipeline.references.at(t[k]).sample.pos
        q = quat[k] = plant.quat
        tilt[k] = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)))))
        if not np.all(np.isfinite(pos[k])):
            completed, reason = False, "state is not finite"
            break
        if np.linalg.norm(pos[k] - ref[k]) > LOST_ERROR_M:
            completed, reason = False, f"position error beyond {LOST_ERROR_M} m at t = {t[k]:.3f} s"
            break
        if plant.on_ground and k > 0:
            completed, reason = False, f"hit the ground at t = {t[k]:.3f} s"
            break
        m = world.sample()
        if link is not None:
            m = link.sensors(m)
        if k == 0:  # the controller starts from the first measurement, read directly
            pipeline.reset(state_from_measurement(m))
        c0 = time.perf_counter_ns()
        command = pipeline.tick(m)
        step_us[k] = (time.perf_counter_ns() - c0) / 1e3
        answer = command.rotor_speed if link is None else link.actuators(command.rotor_speed, m.time_usec)
        if delay_samples == 0:  # no delay: the answer acts over this very period
            world.held = answer
        pending.append(answer)
        rcmd[k] = world.held
        try:
            world.advance(period_us, pending.popleft())
        except (ValueError, FloatingPointError) as exc:
            completed, reason = False, f"plant: {exc}"
            break
        sat[k] = command.saturated
    else:
        k = n
    wall = time.perf_counter() - wall0
    m_ = max(k, 1)
    return RunResult(t[:m_], pos[:m_], ref[:m_], rotor[:m_], rcmd[:m_], tilt[:m_], quat[:m_], sat[:m_], step_us[:m_],
                     wall, completed, reason)
