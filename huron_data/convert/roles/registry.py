"""The role writers, by role name: which roles of a profile convert reads, and what each becomes.

A role of the profile without a writer here (``tf``) is recorded in the episode's
``roles`` but not read. Adding a role is one module with a
:class:`~huron_data.convert.roles.base.RoleWriter` and one line in
:data:`ROLE_WRITERS` (an extension outside huron-data calls
:func:`register_role_writer`). Writers run, and their tables are counted, in
this order.
"""

from __future__ import annotations

from huron_data.convert.roles.actions import ActionsWriter
from huron_data.convert.roles.ar_detections import ArDetectionsWriter
from huron_data.convert.roles.base import RoleWriter
from huron_data.convert.roles.bumper import BumperWriter
from huron_data.convert.roles.camera_info import CameraInfoWriter
from huron_data.convert.roles.cameras import CameraWriter
from huron_data.convert.roles.cmd_vel import CmdVelWriter
from huron_data.convert.roles.odometry import OdometryWriter
from huron_data.convert.roles.scan import ScanWriter
from huron_data.convert.roles.tf_static import TfStaticWriter
from huron_data.errors import UsageError
from huron_data.format.schema import table_spec
from huron_data.readers.profile import Profile

ROLE_WRITERS: dict[str, type[RoleWriter]] = {
    "odometry": OdometryWriter,
    "scan": ScanWriter,
    "bumper": BumperWriter,
    "ar_detections": ArDetectionsWriter,
    "cmd_vel": CmdVelWriter,
    "spherical_info": CameraInfoWriter,  # before the cameras: they take the intrinsics when they finish
    "fisheye_info": CameraInfoWriter,
    "spherical": CameraWriter,
    "fisheye": CameraWriter,
    "tf_static": TfStaticWriter,
    "actions": ActionsWriter,  # episode datasets (RLDS, LeRobot): their per-step actions
}


def register_role_writer(role: str, writer: type[RoleWriter]) -> None:
    """Convert role ``role`` with ``writer`` from now on (in this process); its table must be declared."""
    if not (isinstance(writer, type) and issubclass(writer, RoleWriter)):
        raise UsageError(f"the writer of role {role!r} must be a RoleWriter subclass, not {writer!r}")
    if writer.table is not None:
        table_spec(writer.table)  # an undeclared table fails here, listing the declared ones
    ROLE_WRITERS[role] = writer


def stream_tables() -> list[str]:
    """The tables role writers fill, in writer order (each once)."""
    return list(dict.fromkeys(w.table for w in ROLE_WRITERS.values() if w.table is not None))


def camera_roles(profile: Profile) -> list[str]:
    """The roles of ``profile`` that are converted as cameras."""
    return [r for r in ROLE_WRITERS if r in profile.roles and issubclass(ROLE_WRITERS[r], CameraWriter)]


__all__ = ["ROLE_WRITERS", "camera_roles", "register_role_writer", "stream_tables"]
