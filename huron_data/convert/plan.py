"""The plan of a convert run: its recordings and the profile that reads them, checked before anything is written.

:func:`plan_convert` loads the profile once, finds the recordings once (:func:`~huron_data.convert.inputs.
find_recordings`), picks the built-in profile an episode dataset's own metadata names when the profile asked for
cannot read it, and checks the options that depend on the profile (``topics``, ``camera_models``,
``image_sizes``) against it: each problem is an :class:`~huron_data.stage.OptionError` naming the option, as
:meth:`ConvertOptions.validate` raises for the values themselves. The run then passes the loaded profile to every
episode task.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from huron_data.convert.inputs import RecordingRef, find_recordings
from huron_data.convert.options import ConvertOptions
from huron_data.errors import Hint, HuronError, Message, Placeholder, message_of
from huron_data.readers.profile import PROFILE_HINT, Profile, load_profile, profile_for_dataset


@dataclass(frozen=True)
class ConvertPlan:
    """What a convert run will do: ``options`` (with the profile that reads the inputs), the ``profile``
    loaded, the ``recordings`` found, and ``notes`` for the report (the profile picked by the inputs)."""

    options: ConvertOptions
    profile: Profile
    recordings: tuple[RecordingRef, ...]
    notes: tuple[str, ...] = ()


def plan_convert(options: ConvertOptions) -> ConvertPlan:
    """The plan of ``run_convert(..., options)``: raises :class:`~huron_data.stage.OptionError` for an option the
    profile cannot use and :class:`~huron_data.errors.UsageError` for inputs that name no recording."""
    profile = _load(options, options.profile)
    recordings = find_recordings(options.inputs, group_splits=options.group_splits)
    notes: tuple[str, ...] = ()
    picked = profile_for_inputs(profile, recordings)
    if picked is not None:
        name, note = picked
        options = replace(options, profile=name)
        profile = _load(options, name)
        notes = (note,)
    check_options(options, profile)
    return ConvertPlan(options, profile, tuple(recordings), notes)


def _load(options: ConvertOptions, name: str | Path) -> Profile:
    try:
        return load_profile(name)
    except HuronError as err:
        options.fail("profile", message_of(err))


def profile_for_inputs(profile: Profile, recordings: list[RecordingRef]) -> tuple[str, Message] | None:
    """The built-in profile the inputs' own metadata names, and the note that says so, when ``profile`` cannot
    read them (it has no steps section) and every input is an episode of one known RLDS or LeRobot dataset
    (``berkeley_gnm_sac_son``: ``oxe_sac_son`` / ``lerobot_sac_son``). A profile with a steps section
    (``profile=FILE``) is always kept."""
    if not recordings or profile.steps is not None:
        return None
    episodes = [r.episode for r in recordings]
    if any(e is None for e in episodes):
        return None
    names = {(e.kind, e.directory): e.reader.dataset_name(e.directory) for e in episodes if e is not None}
    picks = {profile_for_dataset(kind, name) for (kind, _), name in names.items()}
    if len(picks) != 1 or None in picks:
        return None
    (pick,) = picks
    shown = ", ".join(sorted(set(names.values())))
    note = Message(
        f"profile {pick!r} picked by the inputs' own metadata ({shown}); ",
        Hint("profile", Placeholder("NAME"), cli=""),
        " overrides it",
    )
    return str(pick), note


def check_options(options: ConvertOptions, profile: Profile) -> None:
    """The options that name roles and cameras, against ``profile`` (its roles, its camera roles and their
    declared models)."""
    from huron_data.cameras.spec import INTRINSIC_MODELS
    from huron_data.convert.roles.registry import camera_roles

    name = options.profile
    unknown = sorted(set(options.topics) - set(profile.roles))
    if unknown:
        options.fail(
            "topics", f"unknown role {unknown[0]!r}; roles of profile {name!r}: {', '.join(sorted(profile.roles))}"
        )
    cameras = camera_roles(profile)
    for field_name, named in (("camera_models", options.camera_models), ("image_sizes", options.image_sizes)):
        for cam in named:
            if cam not in cameras:
                options.fail(
                    field_name,
                    f"unknown camera {cam!r}; cameras of profile {name!r}: {', '.join(cameras) or 'none'}",
                )
    for cam, model in options.camera_models.items():
        spec = profile.cameras.get(cam)
        if model in INTRINSIC_MODELS and (spec is None or spec.model != model):
            options.fail(
                "camera_models",
                Message(
                    f"{cam!r} as {model!r} needs intrinsics in pixels (fx, cx, cy): declare them in a profile (",
                    PROFILE_HINT,
                    ", docs/CAMERAS.md) instead",
                ),
            )


__all__ = ["ConvertPlan", "check_options", "plan_convert", "profile_for_inputs"]
