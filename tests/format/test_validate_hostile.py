"""Corruption that validate used to miss, found by probing a converted dataset (issue 20, item 7).

Each case damages a fresh copy of the sound dataset of ``tests/format/conftest.py`` (two converted bags with
every processor's outputs) the way a person or a stray tool would: files that are not part of the dataset,
fields edited in ``manifest.json``, a byte changed in ``episodes.parquet`` that leaves its values as they were,
a directory placed by hand in ``episodes/``, an entry dropped from the manifest. validate names each in one
line (the file and what to do); a writing command never deletes what huron-data did not write; a reader
warns about an episode directory the manifest does not list.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cli.main import main
from huron_data.convert import convert
from huron_data.errors import DatasetError
from huron_data.format import manifest as manifest_module
from huron_data.format.manifest import writer_lock
from huron_data.format.reader import Dataset
from huron_data.format.validate import validate_dataset
from tests.bagfactory import BagSpec, write_ros1_bag

SMALL = {"spherical": (64, 32)}  # build_dataset's option: with it, a rerun has nothing to convert


def bags_of(sound_dataset: Path) -> list[Path]:
    """The recordings build_dataset converted (beside its dataset)."""
    return [sound_dataset.parent / f"run{i}.bag" for i in range(2)]


def edit_manifest(root: Path, change) -> None:
    path = root / "manifest.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc, indent=2))


def one_line(root: Path, pattern: str) -> str:
    """validate (with and without checksums) finds exactly one problem, matching ``pattern``."""
    for checksums in (True, False):
        problems = validate_dataset(root, checksums=checksums)
        assert len(problems) == 1, problems
        assert "\n" not in problems[0]
        assert re.fullmatch(pattern, problems[0]), problems[0]
    return problems[0]


def run_cli(args, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def rerun_convert(sound_dataset: Path, root: Path, capsys) -> tuple[int, str, str]:
    """`huron-data convert` of the same recordings with the same options: nothing to convert."""
    return run_cli(["convert", *bags_of(sound_dataset), "-o", root, "-q", "--image-size", "spherical=64x32"], capsys)


# ----------------------------------------------------------------- what is not part of the dataset


def test_a_file_in_episodes_is_named(ds_root):
    (ds_root / "episodes" / "README.txt").write_text("notes\n")
    one_line(
        ds_root,
        r"episodes/README\.txt: not written by huron-data \(a file, not an episode directory\); move it out of "
        r".*/episodes: huron-data never deletes it, and every writing command refuses the dataset while it is there",
    )


def test_a_copy_of_an_episode_under_another_name_is_named_and_kept(ds_root, sound_dataset, capsys):
    shutil.copytree(ds_root / "episodes" / "run1", ds_root / "episodes" / "run9")
    one_line(
        ds_root,
        r"episodes/run9: not written by huron-data \(its episode\.json names episode run1: copied or renamed by "
        r"hand\); move it out of .*",
    )
    code, _, err = rerun_convert(sound_dataset, ds_root, capsys)
    assert code == 1 and "episodes/run9" in err and len(err.strip().splitlines()) == 1, err
    assert (ds_root / "episodes" / "run9" / "episode.json").is_file()  # never deleted


def test_a_stray_parquet_at_the_top_of_the_dataset_is_named(ds_root):
    shutil.copy(ds_root / "episodes.parquet", ds_root / "extra.parquet")
    one_line(
        ds_root,
        r"extra\.parquet: a file that is not part of the dataset \(huron-data writes no extra\.parquet there; "
        r"added by hand\?\); move it out of .*",
    )


# ----------------------------------------------------------------- manifest.json against itself and the outputs


def test_duration_edited_in_the_manifest_is_named_and_a_rerun_rewrites_it(ds_root, sound_dataset, capsys):
    edit_manifest(ds_root, lambda d: d["episodes"]["run0"].update(duration_s=99.0))
    one_line(
        ds_root,
        r"manifest\.json: the entry of episode run0 says duration_s 99\.0, but its start_ns and end_ns give 2\.95 "
        r"\(edited\?\); re-run `huron-data convert` on the dataset's inputs to rewrite manifest\.json",
    )
    code, _, err = rerun_convert(sound_dataset, ds_root, capsys)
    assert code == 0, err
    assert validate_dataset(ds_root) == []


def test_duration_edited_in_episode_json_is_named(ds_root):
    path = ds_root / "episodes" / "run0" / "episode.json"
    doc = json.loads(path.read_text())
    doc["duration_s"] = 99.0
    path.write_text(json.dumps(doc, indent=2))
    one_line(
        ds_root,
        r"episode run0: episode\.json says duration_s 99\.0, but its start_ns and end_ns give 2\.95 \(edited\?\); "
        r"restore it, or delete .*episodes/run0 and re-run `huron-data convert` on its sources",
    )


def test_counts_edited_in_the_manifest_are_named_and_healed(ds_root):
    edit_manifest(ds_root, lambda d: d["counts"].update(hours=5.0))
    one_line(
        ds_root,
        r"manifest\.json: counts\.hours says 5\.0, but its complete episodes give 0\.00163\d* \(edited\?\); "
        r"re-run `huron-data convert` on the dataset's inputs to rewrite manifest\.json",
    )
    with writer_lock(ds_root, "test"):  # what every writing command does first
        pass
    assert validate_dataset(ds_root) == []


DERIVED_EDITS = {
    # name: (edit of the manifest's document, the one line validate gives)
    "graph nodes": (
        lambda d: d["derived"]["graph"]["episodes"]["run0"].update(nodes=7),
        r"episode run0: manifest\.json derived\.graph says nodes 7, but graph_nodes\.parquet has 2 rows "
        r"\(outputs\.json; edited\?\); re-run `huron-data graph --force`",
    ),
    "pedestrians rows": (
        lambda d: d["derived"]["pedestrians"]["episodes"]["run0"].update(rows=4),
        r"episode run0: manifest\.json derived\.pedestrians says rows 4, but pedestrians\.parquet has 0 rows "
        r"\(outputs\.json; edited\?\); re-run `huron-data pedestrians --force`",
    ),
    "pedestrians detections": (
        lambda d: d["derived"]["pedestrians"]["episodes"]["run0"]["detections"].update(lidar=3),
        r"episode run0: manifest\.json derived\.pedestrians says detections\.camera \+ detections\.lidar 3, but "
        r"detections\.parquet has 0 rows \(outputs\.json; edited\?\); re-run `huron-data pedestrians --force`",
    ),
    "chain summary": (
        lambda d: d["derived"]["chains"]["summary"].update(anchors=5),
        r"manifest\.json: derived\.chains says summary\.anchors 5, but derived/chain_anchors\.parquet has 0 rows "
        r"\(derived/outputs\.json; edited\?\); re-run `huron-data chain`",
    ),
    "options_key": (
        lambda d: d["derived"]["graph"]["episodes"]["run0"].update(options_key="0123456789abcdef"),
        r"manifest\.json: derived\.graph lists episode run0 as made with options_key 0123456789abcdef, the "
        r"entry's options are \w+ \(edited\?\); re-run `huron-data graph --force`",
    ),
    "a result of another type": (
        lambda d: d["derived"]["graph"]["episodes"]["run0"].update(nodes="seven"),
        r"episode run0: manifest\.json derived\.graph\.episodes\.run0\.nodes: must be an integer, got 'seven' "
        r"\(edited\?\); re-run `huron-data graph --force`",
    ),
    "a summary of another type": (
        lambda d: d["derived"]["chains"]["summary"].update(episodes_without_tags="run1"),
        r"manifest\.json: derived\.chains\.summary\.episodes_without_tags: must be a list, got 'run1' \(edited\?\); "
        r"re-run `huron-data chain`",
    ),
    "an episode that is not there": (
        lambda d: d["derived"]["graph"]["episodes"].update(run7={"nodes": 1, "edges": 0, "tags": 0}),
        r"manifest\.json: derived\.graph lists results of run7, not a complete episode of the dataset \(edited, "
        r"or its entry removed\); re-run `huron-data convert` on the dataset's inputs to drop them \(any writing "
        r"command does\)",
    ),
}


@pytest.mark.parametrize("case", list(DERIVED_EDITS))
def test_derived_edited_in_the_manifest_is_named(ds_root, case):
    edit, pattern = DERIVED_EDITS[case]
    edit_manifest(ds_root, edit)
    one_line(ds_root, pattern)


def test_a_result_of_an_episode_that_is_not_there_is_dropped_by_the_next_writer(ds_root):
    edit_manifest(ds_root, DERIVED_EDITS["an episode that is not there"][0])
    with writer_lock(ds_root, "test"):
        pass
    assert validate_dataset(ds_root) == []
    assert "run7" not in Dataset(ds_root).manifest.derived["graph"].episodes


# ----------------------------------------------------------------- episodes.parquet byte for byte


def test_a_byte_changed_in_episodes_parquet_that_keeps_its_values_is_named_and_healed(ds_root):
    path = ds_root / "episodes.parquet"
    before = pq.read_table(path).to_pylist()
    data = bytearray(path.read_bytes())
    data[1] ^= 0xFF  # the leading magic: readers look at the footer only
    path.write_bytes(bytes(data))
    assert pq.read_table(pa.BufferReader(bytes(data)), page_checksum_verification=True).to_pylist() == before
    one_line(
        ds_root,
        r"episodes\.parquet: its values agree with manifest\.json, but it is not byte for byte the file huron-data "
        r"writes from it \(damaged outside its data pages: its header, footer or page headers\); re-run "
        r"`huron-data convert` on the dataset's inputs to rewrite it",
    )
    with writer_lock(ds_root, "test"):
        pass
    assert validate_dataset(ds_root) == []


# ----------------------------------------------------------------- never delete what huron-data did not write


def test_a_hand_placed_directory_is_named_and_never_deleted(ds_root, sound_dataset, capsys):
    notes = ds_root / "episodes" / "my_notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("look at run1\n")
    one_line(
        ds_root,
        r"episodes/my_notes: not written by huron-data \(no episode\.json\); move it out of .*/episodes: "
        r"huron-data never deletes it, and every writing command refuses the dataset while it is there",
    )
    code, out, err = rerun_convert(sound_dataset, ds_root, capsys)
    assert code == 1 and out == "", (out, err)
    (line,) = err.strip().splitlines()
    assert line.startswith("huron-data: error: ") and "episodes/my_notes (no episode.json)" in line, line
    assert "move it out of" in line and "Traceback" not in err
    assert (notes / "todo.txt").read_text() == "look at run1\n"
    shutil.move(str(notes), str(ds_root.parent / "my_notes"))  # as the line says
    code, out, err = rerun_convert(sound_dataset, ds_root, capsys)
    assert code == 0 and "0 converted, 2 skipped" in out, err
    assert validate_dataset(ds_root) == []


def test_a_directory_placed_while_convert_runs_is_never_replaced(ds_root, sound_dataset, tmp_path, monkeypatch):
    """A directory that appears under an episode's name after the run healed (its check skipped here) is refused
    where convert would exchange it for the new episode and then remove it."""
    bag = write_ros1_bag(tmp_path / "run2.bag", BagSpec(duration_s=3))
    mine = ds_root / "episodes" / "run2"
    mine.mkdir()
    (mine / "data.csv").write_text("1,2,3\n")
    monkeypatch.setattr(manifest_module, "foreign_entries", lambda root, manifest: {}, raising=False)
    with pytest.raises(DatasetError, match=r"episodes/run2 \(no episode\.json\).*move it out of"):
        convert([*bags_of(sound_dataset), bag], ds_root, image_sizes=SMALL, progress=False)
    assert (mine / "data.csv").read_text() == "1,2,3\n"
    assert "run2" not in Dataset(ds_root).episode_ids


def test_an_empty_directory_is_named_and_removed_by_the_next_writer(ds_root):
    (ds_root / "episodes" / "h2").mkdir()
    one_line(
        ds_root,
        r"episodes/h2: an empty directory that manifest\.json does not list; re-run `huron-data convert` on the "
        r"dataset's inputs to remove it \(any writing command does\), or delete it",
    )
    with writer_lock(ds_root, "test"):
        pass
    assert not (ds_root / "episodes" / "h2").exists()
    assert validate_dataset(ds_root) == []


# ----------------------------------------------------------------- an entry dropped from the manifest


def test_an_entry_dropped_from_the_manifest_is_named_and_readers_warn(ds_root, sound_dataset, capsys):
    edit_manifest(ds_root, lambda d: d["episodes"].pop("run1"))
    problems = validate_dataset(ds_root)
    assert len(problems) == 2, problems
    assert problems[0].startswith("episodes.parquet lists 2 episodes, the manifest 1 complete ones;")
    assert re.fullmatch(
        r"episodes/run1: a complete episode that manifest\.json does not list \(a convert killed before it updated "
        r"manifest\.json, or its entry removed by hand\), so readers leave it out; re-run `huron-data convert` on "
        r"the dataset's inputs to take it in \(any writing command does\), or delete it",
        problems[1],
    ), problems[1]
    ds = Dataset(ds_root)
    with pytest.warns(UserWarning) as caught:
        assert ds.episode_ids == ["run0"]
    (warning,) = caught
    text = str(warning.message)
    assert "episodes/run1" in text and "does not list" in text and "`huron-data convert`" in text, text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ds.episode_ids == ["run0"]  # once per Dataset
    code, out, err = rerun_convert(sound_dataset, ds_root, capsys)
    assert code == 0 and "0 converted, 2 skipped" in out, err
    assert validate_dataset(ds_root) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Dataset(ds_root).episode_ids == ["run0", "run1"]
