"""``huron-data convert``: raw recordings into the indexed MCAP + Parquet dataset.

::

    from huron_data.convert import ConvertOptions, run_convert

    report = run_convert("out", ConvertOptions(inputs=("run.bag",), image_sizes={"spherical": (256, 128)}, workers=2))

Modules: :mod:`.options` (what to do), :mod:`.inputs` (recordings from paths, found once as
:class:`~huron_data.convert.inputs.RecordingRef`), :mod:`.plan` (the recordings and the profile, checked
before anything is written), :mod:`.run` (the stage: skip, run, record), :mod:`.task` (one recording -> one
episode directory), :mod:`.episode` (messages dispatched to the role writers),
:mod:`.roles` (one writer per role, registered by name), :mod:`.frames` (the
derived frames table), :mod:`.images` (image bytes).
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "ROLE_WRITERS": "huron_data.convert.roles.registry",
    "ConvertOptions": "huron_data.convert.options",
    "ConvertPlan": "huron_data.convert.plan",
    "ConvertReport": "huron_data.convert.run",
    "EpisodeTask": "huron_data.convert.task",
    "RecordingRef": "huron_data.convert.inputs",
    "RoleWriter": "huron_data.convert.roles.base",
    "convert": "huron_data.convert.run",
    "find_recordings": "huron_data.convert.inputs",
    "plan_convert": "huron_data.convert.plan",
    "register_role_writer": "huron_data.convert.roles.registry",
    "run_convert": "huron_data.convert.run",
    "run_episode_task": "huron_data.convert.task",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
