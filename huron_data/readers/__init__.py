"""Readers for robot recordings (ROS 1 .bag, ROS 2 sqlite3/MCAP, plain MCAP) and topic-role profiles.

::

    from huron_data.readers import open_recording, load_profile, resolve_roles

    with open_recording("run.bag") as rec:
        roles = resolve_roles(rec, load_profile("huron"))
        for msg in rec.iter_messages([roles["odometry"].topic]):
            odom = rec.deserialize(msg)
"""

from huron_data.readers.profile import Profile, RoleBinding, RoleSpec, load_profile, resolve_roles
from huron_data.readers.recording import Message, Recording, TopicInfo, open_recording

__all__ = [
    "Message",
    "Profile",
    "Recording",
    "RoleBinding",
    "RoleSpec",
    "TopicInfo",
    "load_profile",
    "open_recording",
    "resolve_roles",
]
