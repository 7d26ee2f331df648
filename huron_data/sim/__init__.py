"""Simulation: the social force model, the SACSoN social force dataset, and the synthetic HuRoN world.

``social_force`` holds the vectorised model (numpy only); ``simulate`` is the stage that
builds the paper's robot-pedestrian scenarios and writes/reads them (:func:`run_simulate`);
``synth`` is the stage that renders a HuRoN-like world into real bags with ground truth
(:func:`run_synth`). Importing this package is cheap: the submodules load on first use.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "SocialForceParams": "huron_data.sim.social_force",
    "social_force_step": "huron_data.sim.social_force",
    "simulate": "huron_data.sim.social_force",
    "SimulateOptions": "huron_data.sim.options",
    "SimulateReport": "huron_data.sim.simulate",
    "run_simulate": "huron_data.sim.simulate",
    "generate_scenarios": "huron_data.sim.simulate",
    "write_simulation": "huron_data.sim.simulate",
    "load_simulation": "huron_data.sim.simulate",
    "simulation_arrays": "huron_data.sim.simulate",
    "SynthOptions": "huron_data.sim.options",
    "SynthReport": "huron_data.sim.synth",
    "run_synth": "huron_data.sim.synth",
    "synthesize": "huron_data.sim.synth",
    "synthesize_episode": "huron_data.sim.synth",
    "load_truth": "huron_data.sim.synth",
    "SensorConfig": "huron_data.sim.synth",
    "SynthParams": "huron_data.sim.synth_sim",
    "default_world": "huron_data.sim.world",
    "World": "huron_data.sim.world",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
