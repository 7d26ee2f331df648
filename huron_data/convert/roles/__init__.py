"""Role writers: one small class per role of a recording, registered by role name.

::

    from huron_data.convert.roles import ROLE_WRITERS, RoleWriter, register_role_writer

See :mod:`huron_data.convert.roles.base` for the writer API and
:mod:`huron_data.convert.roles.registry` for the table.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "ROLE_WRITERS": "huron_data.convert.roles.registry",
    "ArDetectionsWriter": "huron_data.convert.roles.ar_detections",
    "BumperWriter": "huron_data.convert.roles.bumper",
    "CameraWriter": "huron_data.convert.roles.cameras",
    "CmdVelWriter": "huron_data.convert.roles.cmd_vel",
    "EpisodeContext": "huron_data.convert.roles.base",
    "EpisodeParts": "huron_data.convert.roles.base",
    "OdometryWriter": "huron_data.convert.roles.odometry",
    "RoleWriter": "huron_data.convert.roles.base",
    "ScanWriter": "huron_data.convert.roles.scan",
    "TfStaticWriter": "huron_data.convert.roles.tf_static",
    "camera_roles": "huron_data.convert.roles.registry",
    "register_role_writer": "huron_data.convert.roles.registry",
    "stamp_ns": "huron_data.convert.roles.base",
    "stream_tables": "huron_data.convert.roles.registry",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
