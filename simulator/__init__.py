"""The physics simulator of the flap actuator: ``simulate(Scenario(...)) -> Recording`` and
``simulate_life(LifeScenario(...))``; the gearbox, actuator, sensor and crack models live in
the submodules (simulator/README.md).

The heavy names are exported lazily (PEP 562 ``__getattr__``): ``import simulator`` and
``import simulator.version`` must not import numpy or numba, which keeps ``phm --help`` and
``phm --version`` fast; ``from simulator import simulate`` imports the simulator then.
"""

import importlib

from simulator.version import __version__

__all__ = [
    "Scenario",
    "simulate",
    "Recording",
    "LifeScenario",
    "LifeResult",
    "simulate_life",
    "ActuatorParameters",
    "ema_actuator",
    "GearboxParameters",
    "preset",
    "PRESETS",
    "__version__",
]

#: Lazily exported name -> the submodule that defines it.
_LAZY = {
    "Scenario": "simulator.api",
    "simulate": "simulator.api",
    "Recording": "simulator.api",
    "LifeScenario": "simulator.life",
    "LifeResult": "simulator.life",
    "simulate_life": "simulator.life",
    "ActuatorParameters": "simulator.ema",
    "ema_actuator": "simulator.ema",
    "GearboxParameters": "simulator.params",
    "preset": "simulator.params",
    "PRESETS": "simulator.params",
}


def __getattr__(name: str):
    """Import a lazily exported name's submodule on first access (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'simulator' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
