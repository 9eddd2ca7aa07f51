"""Controllers by name. Each lives in its own module, imported when first asked for."""

from __future__ import annotations

import importlib
from types import MappingProxyType

from flightstack.control.base import Controller
from flightstack.params import VehicleParams

CONTROLLERS = MappingProxyType({
    "successive": "flightstack.control.successive:SuccessiveLinearization",
    "lqg": "flightstack.control.lqg:LQG",
    "feedback_lin": "flightstack.control.feedback_lin:FeedbackLinearization",
    "geometric": "flightstack.control.geometric:Geometric",
})
"""name -> "module:class"; every class takes (params, rate_hz, **weights)"""


def controller_class(name: str) -> type[Controller]:
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    module, cls = CONTROLLERS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_controller(name: str, params: VehicleParams, rate_hz: float, **weights) -> Controller:
    """The controller ``name`` for the model ``params`` at ``rate_hz``, with its default weights
    unless ``weights`` overrides some (each class documents its own)."""
    return controller_class(name)(params, rate_hz, **weights)


def warm_up() -> None:
    """Load (or compile) the compiled kernels of every controller, its estimator and the mixer, with the types a
    flight passes them, by flying two ticks of each on a hover: a controller chosen or rebuilt later (a parameter
    change) then never compiles in a tick."""
    import numpy as np

    from flightstack.control.pipeline import ControlPipeline
    from flightstack.messages import SensorData
    from flightstack.model.attitude import quat_from_euler
    from flightstack.trajectory.analytic import Sinusoid

    params = VehicleParams()
    hover = Sinusoid(amplitude_m=(0.0, 0.0, 0.0), yaw_amplitude_rad=0.0, duration=0.1)
    z = np.zeros(3)
    for name in CONTROLLERS:
        weights = {"mass_tau_s": 1.0} if name == "feedback_lin" else {}
        pipeline = ControlPipeline.following(make_controller(name, params, 250.0, **weights), hover)
        for k in range(2):
            m = SensorData(4000 * k, z, np.array([0.0, 0.0, params.gravity_m_s2]), hover.sample(0.0).pos, z,
                           quat_from_euler(z), z)
            if k == 0:
                pipeline.reset(pipeline.estimate(m))
            pipeline.tick(m)


def prepare_kernels(prog: str) -> None:
    """``warm_up``, saying so on stderr with how long it took when numba's cache had to be filled first (run
    before the vehicle opens its links, so that a cold cache costs startup time, never a sensor timeout)."""
    from flightstack.compiled import kernels_cached
    from flightstack.process import load_kernels

    load_kernels(prog, "the vehicle's kernels", kernels_cached(), warm_up)
