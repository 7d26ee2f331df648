"""Simulation: the social force model and the SACSoN social force dataset.

``social_force`` holds the vectorised model (numpy only); ``simulate`` builds the
paper's robot-pedestrian scenarios and writes/reads them. Importing this package
is cheap: the submodules load on first use.
"""

from __future__ import annotations

from importlib import import_module

_LAZY = {
    "SocialForceParams": "huron_data.sim.social_force",
    "social_force_step": "huron_data.sim.social_force",
    "simulate": "huron_data.sim.social_force",
    "SimulationConfig": "huron_data.sim.simulate",
    "generate_scenarios": "huron_data.sim.simulate",
    "write_simulation": "huron_data.sim.simulate",
    "load_simulation": "huron_data.sim.simulate",
    "simulation_arrays": "huron_data.sim.simulate",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'huron_data.sim' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
