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
