"""Readers for robot recordings (ROS 1 .bag, ROS 2 sqlite3/MCAP, plain MCAP) and topic-role profiles.

::

    from huron_data.readers import open_recording, load_profile, resolve_roles

    with open_recording("run.bag") as rec:
        roles = resolve_roles(rec, load_profile("huron"))
        for msg in rec.iter_messages([roles["odometry"].topic]):
            odom = rec.deserialize(msg)

Writers of real bags (the synthetic world, tests, benchmarks) get their type store,
with the shipped ``.msg`` definitions, from :func:`shipped_typestore`.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "DecodedMessage": "huron_data.readers.recording",
    "EPISODE_FORMATS": "huron_data.readers.episodic",
    "EpisodeReader": "huron_data.readers.episodic",
    "Extrinsic": "huron_data.readers.profile",
    "Message": "huron_data.readers.recording",
    "Profile": "huron_data.readers.profile",
    "Recording": "huron_data.readers.recording",
    "RoleBinding": "huron_data.readers.profile",
    "RoleSpec": "huron_data.readers.profile",
    "TopicInfo": "huron_data.readers.recording",
    "load_profile": "huron_data.readers.profile",
    "open_recording": "huron_data.readers.recording",
    "resolve_roles": "huron_data.readers.profile",
    "shipped_typestore": "huron_data.readers.typestores",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
