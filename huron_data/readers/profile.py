"""Profiles: which topic of a recording plays which role (spherical camera, scan, odometry, ...).

A profile (``schemas/profiles/<name>.yaml``, format in ``schemas/profile.schema.yaml``) lists,
per role, candidate topic names in preference order and the accepted message types.
:func:`resolve_roles` binds roles to topics by override, then by name, then by type.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from huron_data.cameras.models import MODELS, CameraModelError
from huron_data.cameras.spec import CameraSpec
from huron_data.errors import Hint, Message, Placeholder, ProfileError
from huron_data.format.extrinsics import rpy_to_quat
from huron_data.readers.episodic import EPISODE_FORMATS, StepsSpec, check_steps
from huron_data.readers.recording import Recording
from huron_data.readers.ros1scan import normalize_msgtype
from huron_data.resources import profile_path

# ``other``: a role that only an extension's role writer knows (see huron_data.convert.roles)
ROLE_KINDS = ("camera", "camera_info", "scan", "odometry", "bumper", "ar_detections", "twist", "tf", "other")
_TOP_KEYS = {
    "name",
    "description",
    "require_any",
    "roles",
    "cameras",
    "extrinsics",
    "ar_detections",
    "odometry",
    "steps",
    "datasets",
}
_ROLE_KEYS = {"kind", "topics", "types", "required", "by_type", "description"}
_ROLE_REQUIRED = ("kind", "topics", "types")
_EXTRINSIC_KEYS = {"parent", "child", "xyz", "rpy", "quat"}


@dataclass(slots=True, frozen=True)
class RoleSpec:
    """One role: its kind, candidate topic names (preferred first), accepted types, and detection rules."""

    name: str
    kind: str
    topics: tuple[str, ...]
    types: tuple[str, ...]
    required: bool = False
    by_type: bool = True
    # when not empty, only these of ``types`` are bound by type (a PoseStamped is as often a goal as a pose)
    by_type_types: tuple[str, ...] = ()


@dataclass(slots=True, frozen=True)
class RoleBinding:
    """A role bound to a topic; ``how`` is name | type | override | beside (a camera's CameraInfo found next to
    its image topic)."""

    role: str
    topic: str
    msgtype: str
    how: str


@dataclass(frozen=True)
class Extrinsic:
    """A static transform of the profile: the pose of frame ``child`` in frame ``parent`` (T_parent_child),
    ``translation`` in metres and ``rotation`` a quaternion (x, y, z, w; from the profile's ``rpy`` when it gave
    angles). Frame names have no leading ``/``."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]

    @classmethod
    def from_profile(cls, item: Mapping[str, Any]) -> Extrinsic:
        """From a checked ``extrinsics`` entry: parent, child, xyz and rpy (radians) or quat."""
        rotation = item["quat"] if "quat" in item else rpy_to_quat(*[float(v) for v in item["rpy"]])
        x, y, z = (float(v) for v in item["xyz"])
        qx, qy, qz, qw = (float(v) for v in rotation)
        return cls(str(item["parent"]).lstrip("/"), str(item["child"]).lstrip("/"), (x, y, z), (qx, qy, qz, qw))

    def edge(self) -> dict[str, Any]:
        """The transform as an edge of :class:`~huron_data.format.extrinsics.TransformTree` and episode.json."""
        return {"parent": self.parent, "child": self.child, "xyz": list(self.translation), "quat": list(self.rotation)}


@dataclass(slots=True, frozen=True)
class Profile:
    """A loaded, validated profile; ``sha256`` is its file's (part of each converted episode's identity)."""

    name: str
    roles: dict[str, RoleSpec]
    require_any: list[str]
    cameras: dict[str, CameraSpec] = field(default_factory=dict)
    extrinsics: list[Extrinsic] = field(default_factory=list)
    ar_detections: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    path: Path | None = None
    steps: StepsSpec | None = None  # episode datasets (RLDS, LeRobot): what each feature becomes, the step rate
    # odometry from TF (``--topic odometry=/tf``): {"tf_frames": [parent, child]} (default odom -> base_link)
    odometry: dict[str, Any] = field(default_factory=dict)
    # the episode datasets this profile reads by itself: {"format": "rlds" | "lerobot", "names": [...]}
    datasets: dict[str, Any] = field(default_factory=dict)
    sha256: str = ""


def _numbers(value: Any, n: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == n
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def topics_hint(role: str, topic: str) -> Hint:
    """How a message names a topic override: the ``topics`` option (``topics={'scan': '/base_scan'}``, on the
    command line ``--topic scan=/base_scan``)."""
    return Hint("topics", {role: topic})


PROFILE_HINT = Hint("profile", Placeholder("FILE"))  # "or profile=FILE": a profile of one's own


def _check_roles(raw: Any, problems: list[str]) -> dict[str, RoleSpec]:
    roles: dict[str, RoleSpec] = {}
    if not isinstance(raw, dict) or not raw:
        problems.append("'roles' must be a non-empty mapping of role name -> {kind, topics, types, required, by_type}")
        return roles
    for name, spec in raw.items():
        where = f"roles.{name}"
        if not isinstance(spec, dict):
            problems.append(f"{where} must be a mapping")
            continue
        for key in sorted(set(spec) - _ROLE_KEYS):
            problems.append(f"{where}.{key} is not a known key (known: {', '.join(sorted(_ROLE_KEYS))})")
        missing = [k for k in _ROLE_REQUIRED if k not in spec]
        for key in missing:
            problems.append(f"{where}.{key} is missing")
        if missing:
            continue
        if spec["kind"] not in ROLE_KINDS:
            problems.append(f"{where}.kind is {spec['kind']!r}; expected one of {', '.join(ROLE_KINDS)}")
        topics, types = spec["topics"], spec["types"]
        if not isinstance(topics, list) or not all(isinstance(t, str) and t.startswith("/") for t in topics):
            problems.append(f"{where}.topics must be a list of topic names starting with '/'")
            continue
        if (
            not isinstance(types, list)
            or not types
            or not all(isinstance(t, str) and t.count("/") in (1, 2) for t in types)
        ):
            problems.append(f"{where}.types must be a non-empty list of message types like sensor_msgs/msg/LaserScan")
            continue
        flags = {}
        accepted = tuple(normalize_msgtype(t) for t in types)
        by_type_types: tuple[str, ...] = ()
        for key, default in (("required", False), ("by_type", True)):
            value = spec.get(key, default)
            if key == "by_type" and isinstance(value, list):  # only these accepted types are bound by type
                listed = tuple(normalize_msgtype(t) for t in value if isinstance(t, str))
                if not value or len(listed) != len(value) or not set(listed) <= set(accepted):
                    problems.append(f"{where}.by_type must be true, false or a list of some of its types")
                by_type_types, value = listed, True
            if not isinstance(value, bool):
                problems.append(f"{where}.{key} must be true or false, got {value!r}")
            flags[key] = bool(value)
        roles[name] = RoleSpec(
            name,
            spec["kind"],
            tuple(topics),
            accepted,
            flags["required"],
            flags["by_type"],
            by_type_types,
        )
    return roles


def _check_extrinsics(raw: Any, problems: list[str]) -> list[Extrinsic]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        problems.append("'extrinsics' must be a list of {parent, child, xyz, rpy | quat}")
        return []
    out = []
    for i, item in enumerate(raw):
        where = f"extrinsics[{i}]"
        if not isinstance(item, dict):
            problems.append(f"{where} must be a mapping")
            continue
        before = len(problems)
        for key in sorted(set(item) - _EXTRINSIC_KEYS):
            problems.append(f"{where}.{key} is not a known key (known: {', '.join(sorted(_EXTRINSIC_KEYS))})")
        for key in ("parent", "child"):
            if not isinstance(item.get(key), str) or not item.get(key):
                problems.append(f"{where}.{key} is missing or not a frame name")
        if not _numbers(item.get("xyz"), 3):
            problems.append(f"{where}.xyz must be a list of 3 numbers (metres)")
        has_rpy, has_quat = "rpy" in item, "quat" in item
        if has_rpy == has_quat:
            problems.append(f"{where} needs exactly one of rpy (3 numbers, radians) or quat (4 numbers x, y, z, w)")
        elif has_rpy and not _numbers(item["rpy"], 3):
            problems.append(f"{where}.rpy must be a list of 3 numbers (radians)")
        elif has_quat and not _numbers(item["quat"], 4):
            problems.append(f"{where}.quat must be a list of 4 numbers (x, y, z, w)")
        if len(problems) == before:
            out.append(Extrinsic.from_profile(item))
    return out


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def load_profile(name_or_path: str | Path) -> Profile:
    """A profile by built-in name (``huron``) or YAML path, validated; every problem is reported at once.

    Profiles are cached per file and modification time (a convert run loads one many times).
    """
    path = profile_path(name_or_path)
    try:
        stat = path.stat()
    except OSError as err:
        raise ProfileError(f"profile {path} could not be read ({err})") from err
    return _load_profile(path.resolve(), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=32)
def _load_profile(path: Path, _mtime_ns: int, _size: int) -> Profile:
    try:
        raw = path.read_bytes()
        doc = yaml.load(raw.decode("utf-8"), Loader=_YAML_LOADER)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ProfileError(f"profile {path} could not be read as YAML ({err}); fix the file") from err
    if not isinstance(doc, dict):
        raise ProfileError(f"profile {path} must be a YAML mapping with 'roles' and 'require_any'")
    problems: list[str] = []
    for key in sorted(set(doc) - _TOP_KEYS):
        problems.append(f"{key} is not a known key (known: {', '.join(sorted(_TOP_KEYS))})")
    if "roles" not in doc:
        problems.append("roles is missing")
    roles = _check_roles(doc.get("roles"), problems) if "roles" in doc else {}
    require_any = doc.get("require_any", [])
    if not isinstance(require_any, list) or not all(isinstance(r, str) for r in require_any):
        problems.append("require_any must be a list of role names")
        require_any = []
    for role in require_any:
        if roles and role not in roles:
            problems.append(f"require_any names {role!r}, which is not a role (roles: {', '.join(roles)})")
    for role, spec in roles.items():
        camera = role[: -len("_info")] if role.endswith("_info") else None
        if spec.kind == "camera_info" and (not camera or (camera in roles and roles[camera].kind != "camera")):
            problems.append(f"roles.{role}: a camera_info role is named <camera role>_info (e.g. fisheye_info)")
    raw_cameras = doc.get("cameras") or {}
    if not isinstance(raw_cameras, dict):
        problems.append("cameras must be a mapping of camera role -> intrinsics")
        raw_cameras = {}
    cameras: dict[str, CameraSpec] = {}
    for role, cam in raw_cameras.items():
        if roles and (role not in roles or roles[role].kind != "camera"):
            problems.append(f"cameras.{role} is not a role of kind camera")
        if not isinstance(cam, dict) or cam.get("model") not in MODELS:
            problems.append(f"cameras.{role}.model must be one of {', '.join(MODELS)}")
        elif not all(isinstance(cam.get(k), int) and cam[k] > 0 for k in ("width", "height")):
            problems.append(f"cameras.{role} needs positive integer width and height")
        elif not isinstance(cam.get("frame_id"), str):
            problems.append(f"cameras.{role}.frame_id is missing")
        else:
            try:
                cameras[str(role)] = CameraSpec.from_declaration(str(role), cam)
            except CameraModelError as err:  # lens keys, projections, polygons
                problems.append(f"cameras.{role}: {err}")
    extrinsics = _check_extrinsics(doc.get("extrinsics"), problems)
    steps = check_steps(doc.get("steps"), problems)
    ar_detections = doc.get("ar_detections") or {}
    if not isinstance(ar_detections, dict):
        problems.append("ar_detections must be a mapping such as {frame_id: fisheye_optical}")
        ar_detections = {}
    odometry = doc.get("odometry") or {}
    frames = odometry.get("tf_frames", ["odom", "base_link"]) if isinstance(odometry, dict) else None
    if not isinstance(odometry, dict) or set(odometry) - {"tf_frames"}:
        problems.append("odometry must be a mapping such as {tf_frames: [odom, base_link]}")
        odometry = {}
    elif not (isinstance(frames, list) and len(frames) == 2 and all(isinstance(f, str) and f for f in frames)):
        problems.append("odometry.tf_frames must be [parent, child], e.g. [odom, base_link]")
    datasets = doc.get("datasets") or {}
    if not (
        isinstance(datasets, dict)
        and set(datasets) <= {"format", "names"}
        and datasets.get("format", "rlds") in EPISODE_FORMATS
        and isinstance(datasets.get("names", []), list)
        and all(isinstance(n, str) for n in datasets.get("names", []))
    ):
        problems.append(f"datasets must be {{format: {' | '.join(EPISODE_FORMATS)}, names: [dataset names]}}")
        datasets = {}
    name = doc.get("name", path.stem)
    if not isinstance(name, str):
        problems.append("name must be a string")
    if problems:
        raise ProfileError(f"profile {path} is invalid: " + "; ".join(problems))
    return Profile(
        name,
        roles,
        list(require_any),
        cameras,
        extrinsics,
        dict(ar_detections),
        str(doc.get("description", "")),
        path,
        steps,
        odometry=dict(odometry),
        datasets=dict(datasets),
        sha256=hashlib.sha256(raw).hexdigest(),
    )


def _recording_name(rec: Recording) -> str:
    return str(rec.paths[0]) if len(rec.paths) == 1 else f"{rec.paths[0]} (+{len(rec.paths) - 1} files)"


def _listing(rec: Recording) -> str:
    if not rec.topics:
        return "(no topics)"
    return ", ".join(f"{t.name} ({t.msgtype}, {t.count} msgs)" for t in rec.topics.values())


def resolve_roles(rec: Recording, profile: Profile, overrides: dict[str, str] | None = None) -> dict[str, RoleBinding]:
    """Bind each role of the profile to a topic of the recording; unbound optional roles are left out.

    ``overrides`` (role -> topic) are what convert's ``topics`` option holds; messages name that option. A
    recording needs one of the profile's ``require_any`` roles unless ``overrides`` bind roles explicitly.
    """
    file = _recording_name(rec)
    bindings: dict[str, RoleBinding] = {}
    for role, topic in (overrides or {}).items():
        spec = profile.roles.get(role)
        given = topics_hint(role, topic)
        if spec is None:
            raise ProfileError(
                Message(given, f": profile {profile.name} has no role {role!r}; roles are {', '.join(profile.roles)}")
            )
        info = rec.topics.get(topic)
        if info is None:
            raise ProfileError(Message(given, f": {file} has no topic {topic}; it has {_listing(rec)}"))
        if info.msgtype not in spec.types:
            raise ProfileError(
                Message(
                    given,
                    f": topic {topic} in {file} has type {info.msgtype}; role {role} accepts {', '.join(spec.types)}",
                )
            )
        bindings[role] = RoleBinding(role, topic, info.msgtype, "override")

    for role, spec in profile.roles.items():
        if role in bindings:
            continue
        for topic in spec.topics:
            info = rec.topics.get(topic)
            if info is None:
                continue
            if info.msgtype not in spec.types:
                raise ProfileError(
                    Message(
                        f"topic {topic} in {file} has type {info.msgtype}; role {role} accepts "
                        f"{', '.join(spec.types)}; pass ",
                        topics_hint(role, "/other"),
                        " or ",
                        PROFILE_HINT,
                    )
                )
            bindings[role] = RoleBinding(role, topic, info.msgtype, "name")
            break

    # a camera's CameraInfo beside its image topic (/cam/image_raw/compressed -> /cam/camera_info)
    for role, spec in profile.roles.items():
        camera = bindings.get(role[: -len("_info")]) if spec.kind == "camera_info" and role.endswith("_info") else None
        if role in bindings or camera is None:
            continue
        for topic in camera_info_candidates(camera.topic):
            info = rec.topics.get(topic)
            if info is not None and info.msgtype in spec.types:
                bindings[role] = RoleBinding(role, topic, info.msgtype, "beside")
                break

    taken = {b.topic for b in bindings.values()}
    by_type: dict[str, list[str]] = {}
    for role, spec in profile.roles.items():
        if role in bindings or not spec.by_type:
            continue
        eligible = spec.by_type_types or spec.types
        found = [t.name for t in rec.topics.values() if t.msgtype in eligible and t.name not in taken]
        if len(found) > 1:
            listed = ", ".join(f"{n} ({rec.topics[n].msgtype}, {rec.topics[n].count} msgs)" for n in found)
            raise ProfileError(
                Message(f"role {role} is ambiguous in {file}: {listed}; choose with ", topics_hint(role, found[0]))
            )
        if found:
            by_type[role] = found
    claimed: dict[str, list[str]] = {}
    for role, found in by_type.items():
        claimed.setdefault(found[0], []).append(role)
    for topic, roles in claimed.items():
        if len(roles) > 1:
            choices: list[str | Hint] = []
            for r in roles:
                choices += [" or ", topics_hint(r, topic)] if choices else [topics_hint(r, topic)]
            raise ProfileError(
                Message(
                    f"topic {topic} in {file} could fill roles {', '.join(roles)} (by type "
                    f"{rec.topics[topic].msgtype}); choose with ",
                    *choices,
                )
            )
        bindings[roles[0]] = RoleBinding(roles[0], topic, rec.topics[topic].msgtype, "type")

    for role, spec in profile.roles.items():
        if spec.required and role not in bindings:
            names = ", ".join(spec.topics) or "(none)"
            raise ProfileError(
                Message(
                    f"required role {role} ({', '.join(spec.types)}; names tried: {names}) is not in {file}; "
                    f"it has {_listing(rec)}; pass ",
                    topics_hint(role, "/name"),
                    " or ",
                    PROFILE_HINT,
                )
            )
    # roles bound on request (``topics``) count: the user said what the recording is for
    if profile.require_any and not overrides and not any(r in bindings for r in profile.require_any):
        raise ProfileError(
            Message(
                f"{file} has none of the roles {', '.join(profile.require_any)} of profile {profile.name}; "
                f"it has {_listing(rec)}; pass ",
                topics_hint("ROLE", "/name"),
                " or ",
                PROFILE_HINT,
            )
        )
    return {role: bindings[role] for role in profile.roles if role in bindings}


def with_camera_model(cam: Mapping[str, Any], model: str) -> dict[str, Any]:
    """A camera declaration (a :meth:`CameraSpec.params`, or ``{}`` for a camera the profile does not declare)
    switched to ``model`` (``camera_models={'spherical': 'equirectangular'}``): the other model's parameters are
    dropped, the frame and mount height kept; a switch to ``dual_fisheye`` takes the RICOH THETA S lenses of the
    huron profile."""
    if model == cam.get("model"):
        return dict(cam)
    out: dict[str, Any] = {k: cam[k] for k in ("width", "height", "frame_id", "mount_height_m") if k in cam}
    out["model"] = model
    if model == "dual_fisheye":
        theta = load_profile("huron").cameras["spherical"].params()
        out.update({k: theta[k] for k in ("lenses", "occlusions") if k in theta})
    return out


def builtin_profile_names() -> list[str]:
    """The names of the profiles shipped in ``schemas/profiles``."""
    from huron_data.resources import schemas_root

    return sorted(p.stem for p in (schemas_root() / "profiles").glob("*.yaml"))


def profile_for_dataset(kind: str, name: str) -> str | None:
    """The built-in profile whose ``datasets`` names the episode dataset ``name`` of format ``kind``, if one."""
    found = [
        p
        for p in builtin_profile_names()
        if (d := load_profile(p).datasets) and d.get("format") == kind and name in d.get("names", [])
    ]
    return found[0] if len(found) == 1 else None


def camera_info_candidates(image_topic: str) -> list[str]:
    """Where a camera's CameraInfo is published beside its image topic, nearest first: ``/cam/camera_info`` for
    ``/cam/image_raw``, ``/cam/image_raw/compressed`` or ``/cam/image/compressed``; the image topic's own
    ``.../camera_info`` too. Never the bare ``/camera_info``, which two cameras would share."""
    parts = [p for p in image_topic.split("/") if p]
    if parts and parts[-1] in ("compressed", "theora", "compressedDepth"):
        parts = parts[:-1]
    out = ["/" + "/".join([*parts, "camera_info"])] if parts else []
    while len(parts) > 1:
        parts = parts[:-1]
        out.append("/" + "/".join([*parts, "camera_info"]))
    return out
