"""The readers never return wrong data silently (issue 11, item 5).

Cheap checks run on every open and read (sizes and row counts against the inventories,
page checksums of tables, the MCAP magic and each image's own length prefix, episode.json
against the manifest, a re-convert since the Dataset was opened); ``verify=True`` adds
every file's checksum. Each problem is a DatasetError naming the file.
"""

from __future__ import annotations

import pickle
import shutil
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from huron_data.convert import convert
from huron_data.errors import DatasetError
from huron_data.format.reader import Dataset
from tests.format.test_validate import EPISODE, MCAP, edir, edit_episode_json, flip, truncate

# the fixtures sound_dataset and ds_root are in tests/format/conftest.py


def _payload_offset(root, frame: int = 1, size: str = "full") -> tuple[str, int, int]:
    path, offset, length = Dataset(root).image_location(EPISODE, "spherical", frame, size)
    return str(path), offset, length


# ----------------------------------------------------------------- images


def test_a_flipped_byte_inside_an_image_is_caught_by_verify(ds_root):
    path, offset, length = _payload_offset(ds_root)
    good = Dataset(ds_root).image(EPISODE, "spherical", 1)
    flip(ds_root / "episodes" / EPISODE / MCAP, offset + length // 2)
    # the cheap checks cannot see a byte inside the JPEG; verify=True checks the file's checksum on first use
    assert Dataset(ds_root).image(EPISODE, "spherical", 1) != good
    with pytest.raises(
        DatasetError, match=rf"{path}: fails its xxh3_128 checksum: it is damaged; run `huron-data validate"
    ):
        Dataset(ds_root, verify=True).image(EPISODE, "spherical", 1)


def test_an_image_whose_length_prefix_is_damaged_is_an_error(ds_root):
    path, offset, length = _payload_offset(ds_root)
    flip(ds_root / "episodes" / EPISODE / MCAP, offset - 2)
    with pytest.raises(
        DatasetError,
        match=rf"{path}: frame 1 of spherical \({length} bytes at byte {offset}\) does not match the MCAP message "
        r"there: the file or frames\.parquet is damaged; run `huron-data validate",
    ):
        Dataset(ds_root).image(EPISODE, "spherical", 1)


def test_an_image_without_its_jpeg_end_marker_is_an_error(ds_root):
    path, offset, length = _payload_offset(ds_root, 2, "small")
    flip(ds_root / "episodes" / EPISODE / "images/spherical_64x32.mcap", offset + length - 1)
    with pytest.raises(DatasetError, match=rf"{path}: frame 2 of spherical at byte {offset} is not a complete JPEG"):
        Dataset(ds_root).image(EPISODE, "spherical", 2, size="small")


def test_a_truncated_or_unterminated_image_file_is_an_error(ds_root):
    mcap = ds_root / "episodes" / EPISODE / MCAP
    size = mcap.stat().st_size
    truncate(mcap)
    with pytest.raises(
        DatasetError, match=rf"{mcap}: has {size // 2} bytes, episode\.json lists {size}: it was modified"
    ):
        Dataset(ds_root).image(EPISODE, "spherical", 0)
    mcap.write_bytes(b"\0" * size)
    with pytest.raises(DatasetError, match=rf"{mcap}: does not begin and end with the MCAP magic: it is damaged"):
        Dataset(ds_root).image(EPISODE, "spherical", 0)


# ----------------------------------------------------------------- tables


def test_a_deleted_table_the_episode_says_has_rows_is_an_error_not_an_empty_table(ds_root):
    rows = Dataset(ds_root).table("odometry", EPISODE).num_rows
    path = edir(ds_root) / "odometry.parquet"
    path.unlink()
    with pytest.raises(
        DatasetError,
        match=rf"{path}: the file is missing, but episode\.json lists it with {rows} rows; run `huron-data",
    ):
        Dataset(ds_root).table("odometry", EPISODE)


def test_a_truncated_or_flipped_table_is_an_error_naming_it(ds_root):
    path = edir(ds_root) / "scan.parquet"
    size = path.stat().st_size
    data = path.read_bytes()
    truncate(path)
    with pytest.raises(DatasetError, match=rf"{path}: has {size // 2} bytes, episode\.json lists {size}"):
        Dataset(ds_root).table("scan", EPISODE)
    # one byte of a data page: the page checksums catch it on any read, verify by the file checksum first
    column = pq.ParquetFile(path.with_name("odometry.parquet")).metadata.row_group(0).column(1)
    path.write_bytes(data)
    flip(edir(ds_root) / "odometry.parquet", column.data_page_offset + column.total_compressed_size // 2)
    odometry = edir(ds_root) / "odometry.parquet"
    with pytest.raises(
        DatasetError, match=rf"{odometry}: cannot be read as Parquet \(.*CRC checksum verification failed"
    ):
        Dataset(ds_root).table("odometry", EPISODE)
    with pytest.raises(
        DatasetError, match=rf"{odometry}: fails its xxh3_128 checksum \(episode\.json\): it is damaged"
    ):
        Dataset(ds_root, verify=True).table("odometry", EPISODE)


def test_a_table_rewritten_with_other_rows_is_an_error(ds_root):
    path = edir(ds_root) / "bumper.parquet"
    t = pq.read_table(path)
    pq.write_table(t.slice(0, 3), path)
    with pytest.raises(DatasetError, match=rf"{path}: has \d+ bytes, episode\.json lists \d+: it was modified"):
        Dataset(ds_root).table("bumper", EPISODE)


def test_processor_tables_are_checked_against_their_inventory(ds_root):
    peds = edir(ds_root) / "pedestrians.parquet"
    peds.unlink()
    with pytest.raises(DatasetError, match=rf"{peds}: the file is missing, but outputs\.json lists it with 0 rows"):
        Dataset(ds_root).table("pedestrians", EPISODE)
    (edir(ds_root) / "outputs.json").unlink()
    with pytest.raises(
        DatasetError,
        match=rf"{peds}: the file is missing, but derived\.pedestrians of manifest\.json lists the episode as "
        r"processed; re-run `huron-data pedestrians --force`",
    ):
        Dataset(ds_root).table("pedestrians", EPISODE)
    pairs = ds_root / "derived" / "chain_pairs.parquet"
    truncate(pairs)
    with pytest.raises(DatasetError, match=rf"{pairs}: has \d+ bytes, derived/outputs\.json lists \d+"):
        Dataset(ds_root).derived_table("chain_pairs")


def test_a_stream_the_recording_did_not_have_still_reads_as_empty(ds_root):
    ds = Dataset(ds_root)
    meta = ds.episode_meta(EPISODE)
    assert "imu" not in meta.tables
    # a processor table not written yet (no inventory entry, no derived entry) is empty as before
    (edir(ds_root) / "outputs.json").unlink()
    for name in ("pedestrians", "detections"):
        (edir(ds_root) / f"{name}.parquet").unlink()
    with ds.manifest_transaction() as m:
        del m.derived["pedestrians"]
    assert Dataset(ds_root).table("pedestrians", EPISODE).num_rows == 0


# ----------------------------------------------------------------- episode.json


def test_an_edited_episode_json_is_an_error_naming_the_fields(ds_root):
    edit_episode_json(ds_root, lambda d: d["cameras"]["fisheye"].update(fx=1.0))
    path = edir(ds_root) / "episode.json"
    with pytest.raises(
        DatasetError,
        match=rf"{path} differs from the manifest's entry for episode '{EPISODE}' at cameras\.fisheye\.fx: it was "
        r"edited or damaged; restore it, or delete .* and re-run `huron-data convert` on its sources",
    ):
        Dataset(ds_root).camera_model(EPISODE, "fisheye")


# ----------------------------------------------------------------- a re-convert while a reader is open


def _reconvert(root, **options) -> None:
    sources = [s.path for s in Dataset(root).episode_meta(EPISODE).sources]
    report = convert(sources, root, progress=False, image_sizes={"spherical": (64, 32)}, **options)
    assert [r.status for r in report.results if r.episode_id == EPISODE] == ["done"], report.results


def test_a_dataset_opened_before_a_reconvert_notices_in_this_process_and_in_workers(ds_root, tmp_path):
    ds = Dataset(ds_root)
    ds.frames(EPISODE, "spherical")  # metadata and frame locations are cached
    pickled = tmp_path / "ds.pickle"
    pickled.write_bytes(pickle.dumps(ds))  # what a data-loader worker gets
    _reconvert(ds_root, copy_jpeg_quality=70)
    expected = rf"episode '{EPISODE}' of {ds_root} was re-converted after this Dataset was opened"
    with pytest.raises(DatasetError, match=expected):
        # the training copies are re-encoded (at the new quality): their file is another; the full-size frames
        # are the recorded JPEG bytes, copied, so that file may come out the same
        ds.image(EPISODE, "spherical", 0, size="small")
    code = (
        f"import pickle; ds = pickle.loads(open({str(pickled)!r}, 'rb').read()); ds.image({EPISODE!r}, 'spherical', 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 1 and "DatasetError: " + expected.replace("\\", "")[:40] in done.stderr.replace(
        "\\", ""
    ), done.stderr
    # opened again, it reads the new conversion
    assert Dataset(ds_root).image(EPISODE, "spherical", 0)[:2] == b"\xff\xd8"


def test_an_episode_removed_under_an_open_dataset_is_a_clear_error(ds_root):
    ds = Dataset(ds_root)
    ds.frames(EPISODE, "spherical")
    pickled = pickle.dumps(ds)
    shutil.rmtree(edir(ds_root))
    worker = pickle.loads(pickled)
    with pytest.raises(DatasetError, match=rf"episode '{EPISODE}' of {ds_root} is gone \(.*episode\.json is missing\)"):
        worker.image(EPISODE, "spherical", 0)


torch = pytest.importorskip("torch")
no_chain_warning = pytest.mark.filterwarnings("ignore:.*has no chained pairs")


@no_chain_warning
def test_a_torch_dataset_built_before_a_reconvert_notices(ds_root):
    from torch.utils.data import DataLoader

    from huron_data import TorchDataset

    tds = TorchDataset(ds_root, task="policy", split="all")
    assert "goal_chained" in tds[0]
    _reconvert(ds_root, copy_jpeg_quality=70)
    for workers in (0, 1):
        fresh = pickle.loads(pickle.dumps(tds))  # as DataLoader workers receive it
        loader = DataLoader(fresh, batch_sampler=fresh.batch_sampler(batch_size=2, num_batches=1), num_workers=workers)
        with pytest.raises(DatasetError, match=rf"episode '{EPISODE}' of {ds_root} was re-converted after"):
            next(iter(loader))


@no_chain_warning
def test_a_torch_dataset_with_verify_checks_checksums(ds_root):
    from huron_data import TorchDataset

    small = edir(ds_root) / "images/spherical_64x32.mcap"
    _, offset, length = _payload_offset(ds_root, 0, "small")
    flip(small, offset + length // 2)
    tds = TorchDataset(ds_root, task="policy", split="all", verify=True)
    with pytest.raises(DatasetError, match=rf"{small}: fails its xxh3_128 checksum"):
        tds[0]
