"""Options declared once: a field's default, choices, bounds, flag and help live on the options class, and the
command line is built from them (huron_data.options, cli/options.py)."""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass

import click
import pytest
from click.testing import CliRunner

from cli.options import build, defaults_of, flag_for, stage_options
from huron_data.errors import UsageError
from huron_data.options import Choice, comma_list, declared_options, flag_of, key_values, option, workers_field
from huron_data.stage import OptionError, StageOptions, how


class Colour(Choice):
    RED = "red"
    DARK_BLUE = "dark-blue"


class Images(Choice):
    FULL = "full"
    SMALL = "small"


@dataclass(frozen=True)
class PaintOptions(StageOptions):
    colour: Colour = option(Colour.RED, help="Paint colour.")
    coats: int = option(2, minimum=1, maximum=5, help="Coats of paint.")
    gloss: float | None = option(None, flag="--shine", minimum=0.0, maximum=1.0, help="Gloss.", default_help="matt")
    edges: bool = option(True, flag="--no-edges", help="Skip the edges.")
    images: Images = option(Images.FULL, flag="--small-images", takes_no_value=True, flag_value=Images.SMALL, help="x")
    labels: dict[str, str] = option(
        default_factory=dict, flag="--label", multiple=True, parse=key_values("--label"), help="KEY=VALUE."
    )
    rooms: tuple[str, ...] = option((), metavar="A[,B]", parse=comma_list, help="Rooms to paint.")
    note: str = "python only"  # no declaration: not on the command line
    workers: int = workers_field()
    dry: bool = how(False, help="Only say what would be painted.")

    def validate(self) -> None:
        if self.gloss is not None and self.colour == Colour.DARK_BLUE and self.gloss > 0.5:
            self.fail("gloss", "dark-blue comes in matt or satin only (at most 0.5)")


@click.command("paint")
@stage_options(PaintOptions)
def paint(**given: object) -> None:
    options = build(PaintOptions, dict(given))
    click.echo(json.dumps({**options.to_json(), "workers": options.workers, "dry": options.dry}, sort_keys=True))


def run(*args: str) -> click.testing.Result:
    return CliRunner().invoke(paint, list(args), standalone_mode=False, catch_exceptions=True)


def test_a_choice_reads_as_its_value_everywhere():
    c = Colour.DARK_BLUE
    assert c == "dark-blue" and hash(c) == hash("dark-blue") and c in {"dark-blue": 1}
    assert (str(c), f"{c}", f"{c:>10}", repr(c)) == ("dark-blue", "dark-blue", " dark-blue", "'dark-blue'")
    assert json.dumps({"c": c}) == '{"c": "dark-blue"}'
    assert pickle.loads(pickle.dumps(c)) is c
    assert Colour.values() == ("red", "dark-blue")
    with pytest.raises(ValueError, match="must be one of red, dark-blue, got 'green'"):
        Colour.parse("green")


def test_strings_become_members_and_keys_do_not_change():
    given = PaintOptions(colour="dark-blue")
    assert given.colour is Colour.DARK_BLUE
    assert given.key == PaintOptions(colour=Colour.DARK_BLUE).key
    assert given.to_json()["colour"] == "dark-blue" and type(given.to_json()["colour"]) is str
    with pytest.raises(OptionError) as err:
        PaintOptions(colour="green")
    assert err.value.option == "colour"
    assert str(err.value) == "PaintOptions.colour: must be one of red, dark-blue, got 'green'"


def test_the_declarations_list_what_the_command_line_shows():
    names = [d.name for d in declared_options(PaintOptions)]
    assert names == ["colour", "coats", "gloss", "edges", "images", "labels", "rooms", "workers", "dry"]
    assert flag_of(PaintOptions, "gloss") == "--shine"
    assert flag_of(PaintOptions, "coats") == "--coats"
    assert flag_of(PaintOptions, "note") is None
    # how-fields stay out of the key whether or not they are on the command line
    assert "workers" not in PaintOptions().to_json() and "dry" not in PaintOptions().to_json()


def test_the_click_options_carry_the_declared_defaults_types_and_help():
    params = {p.name: p for p in paint.params}
    assert defaults_of(paint) == {
        "colour": "red",
        "coats": 2,
        "gloss": None,
        "edges": True,
        "images": "full",
        "labels": (),
        "rooms": None,
        "workers": 1,
        "dry": False,
    }
    assert list(params["colour"].type.choices) == ["red", "dark-blue"]
    assert (params["coats"].type.min, params["coats"].type.max) == (1, 5)
    assert set(params["workers"].opts) == {"--workers", "-j"}
    help_text = CliRunner().invoke(paint, ["--help"]).output
    assert "--shine FLOAT RANGE" in help_text and "[default: matt]" in help_text
    assert "--rooms A[,B]" in help_text and "--note" not in help_text
    assert "[default: 2; 1<=x<=5]" in help_text


def test_what_the_command_line_gives_builds_the_options():
    out = run(
        "--colour", "dark-blue", "--coats", "3", "--shine", "0.25", "--no-edges", "--small-images",
        "--label", "a=1", "--label", "b = 2", "--rooms", "hall,,kitchen", "-j", "4", "--dry",
    )  # fmt: skip
    assert out.exception is None, out.output
    got = json.loads(out.output)
    assert got == {
        "colour": "dark-blue",
        "coats": 3,
        "gloss": 0.25,
        "edges": False,
        "images": "small",
        "labels": {"a": "1", "b": "2"},
        "rooms": ["hall", "kitchen"],
        "note": "python only",
        "workers": 4,
        "dry": True,
    }
    # nothing given: the class defaults, not click's
    assert json.loads(run().output) == {
        **{k: v for k, v in PaintOptions().to_json().items()},
        "workers": 1,
        "dry": False,
    }


def test_bad_values_are_refused_with_the_declared_flag():
    out = run("--coats", "9")
    assert isinstance(out.exception, click.BadParameter) and out.exception.param.name == "coats"
    assert "9 is not in the range 1<=x<=5" in out.exception.format_message()
    out = run("--label", "novalue")
    assert isinstance(out.exception, UsageError) and str(out.exception) == "--label expects KEY=VALUE, got 'novalue'"
    # a problem validate() finds names the field, and the command line turns that into the flag
    out = run("--colour", "dark-blue", "--shine", "0.9")
    assert isinstance(out.exception, OptionError) and out.exception.option == "gloss"
    assert flag_for(paint, out.exception.option) == "--shine"


def test_the_cli_names_the_flag_of_a_bad_option(capsys):
    """End to end through huron-data's own entry point: the library says the field, the user reads the flag."""
    from cli.main import main

    with pytest.raises(SystemExit) as code:
        main(["pedestrians", "nowhere", "--score", "2"])
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert "--score: must be a score in [0, 1], got 2.0" in err and "score_threshold" not in err


def test_a_bool_that_defaults_to_true_needs_a_no_flag():
    @dataclass(frozen=True)
    class Switch(StageOptions):
        on: bool = option(True, help="Never off.")

    with pytest.raises(ValueError, match="on: a bool option that defaults to True needs a --no-... flag"):
        stage_options(Switch)(lambda **given: None)
