"""hybridauv: motion control of AUVs with hybrid actuators.

The few entry points a user needs, importable from here::

    from hybridauv import load_vehicle, load_controller, ControlStack, run_closed_loop
    from hybridauv import load_scenario, run_scenario

Each is loaded on first use (importing ``hybridauv`` alone loads no numerical library, so the
command line can set its threading first). Conventions (SI, SNAME/NED) are stated once in
``docs/architecture.md``.
"""

from importlib import import_module

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_ENTRY_POINTS = {
    "load_vehicle": "hybridauv.vehicle.forms",
    "load_controller": "hybridauv.control.laws",
    "ControlStack": "hybridauv.stack.stack",
    "run_closed_loop": "hybridauv.simulation.closed_loop",
    "load_scenario": "hybridauv.scenarios.schema",
    "run_scenario": "hybridauv.scenarios.runner",
}

__all__ = ["__version__", *_ENTRY_POINTS]


def __getattr__(name: str):
    if name in _ENTRY_POINTS:
        value = getattr(import_module(_ENTRY_POINTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hybridauv' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
