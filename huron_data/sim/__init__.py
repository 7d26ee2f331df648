"""Simulation: the social force model, the SACSoN social force dataset, and the synthetic HuRoN world.

``social_force`` holds the vectorised model (numpy only); ``simulate`` builds the
paper's robot-pedestrian scenarios and writes/reads them; ``synth`` renders a
HuRoN-like world into real bags with ground truth. Importing this package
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
    "synthesize": "huron_data.sim.synth",
    "synthesize_episode": "huron_data.sim.synth",
    "load_truth": "huron_data.sim.synth",
    "SensorConfig": "huron_data.sim.synth",
    "SynthParams": "huron_data.sim.synth_sim",
    "default_world": "huron_data.sim.world",
    "World": "huron_data.sim.world",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'huron_data.sim' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
