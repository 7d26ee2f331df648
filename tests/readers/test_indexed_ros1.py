"""The indexed ROS 1 reading of convert (one pread per chunk, messages as views) against rosbags' own reader.

huron-data reads indexed ROS 1 bags through rosbags' index but slices the messages out of each chunk itself
(:meth:`Ros1IndexedSource._indexed_messages`). These tests hold it to rosbags' ``Reader.messages`` on the real
recordings: the same messages, bytes and times in the same order, for uncompressed, bz2 and lz4 chunks; and a
damaged index entry is a one-line ReaderError naming the chunk, as before.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag1 import Reader

from huron_data.errors import ReaderError
from huron_data.readers.sources import Ros1IndexedSource, _KeyCounter

REAL = Path(__file__).resolve().parent.parent / "data" / "realbags"
BAGS = ["tilt_laser.bag", "husky_gps_data.bag", "aruco_images.bag", "turtlesim_bz2.bag", "turtlesim_lz4.bag"]


def _rosbags_messages(path: Path) -> list[tuple[int, str, bytes]]:
    with Reader(path) as reader:
        return [(t, conn.topic, bytes(data)) for conn, t, data in reader.messages()]


@pytest.mark.parametrize("name", BAGS)
def test_every_message_equals_rosbags_reader(name):
    path = REAL / name
    source = Ros1IndexedSource(path, _KeyCounter())
    try:
        topic_of = {c.key: c.topic for c in source.conns}
        ours = [(t, topic_of[key], bytes(data)) for t, key, data in source.iter_raw(source.conns)]
    finally:
        source.close()
    theirs = _rosbags_messages(path)
    assert len(ours) == len(theirs) > 0
    assert ours == theirs


def test_messages_are_views_of_immutable_chunk_bytes():
    """The image writer keeps what it is given until it is written: the views must be of bytes, not of a
    buffer that a later chunk could overwrite."""
    source = Ros1IndexedSource(REAL / "aruco_images.bag", _KeyCounter())
    try:
        views = [data for _, _, data in source.iter_raw(source.conns)]
    finally:
        source.close()
    assert all(isinstance(v, memoryview) and isinstance(v.obj, bytes) for v in views)
    # every view still holds its message after the whole bag was read
    assert [bytes(v) for v in views] == [m for _, _, m in _rosbags_messages(REAL / "aruco_images.bag")]


def test_a_subset_of_connections_is_the_subset_in_order():
    path = REAL / "husky_gps_data.bag"
    source = Ros1IndexedSource(path, _KeyCounter())
    try:
        pick = [c for c in source.conns if c.count][:2]
        topics = {c.topic for c in pick}
        ours = [(t, bytes(d)) for t, _, d in source.iter_raw(pick)]
    finally:
        source.close()
    theirs = [(t, m) for t, topic, m in _rosbags_messages(path) if topic in topics]
    assert ours == theirs and ours


def test_an_index_entry_pointing_into_the_wrong_place_names_the_chunk(tmp_path):
    """Overwrite the record-header length of the first message of the first chunk: rosbags' index still points
    there, and the reader says which chunk could not be read instead of raising struct or index errors."""
    bag = tmp_path / "damaged.bag"
    shutil.copy(REAL / "tilt_laser.bag", bag)
    with Reader(bag) as reader:
        first = min(reader.indexes[c.id][0] for c in reader.connections if reader.indexes[c.id])
        datapos = reader.chunks[first.chunk_pos].datapos
    with open(bag, "r+b") as f:
        f.seek(datapos + first.offset)
        f.write(struct.pack("<I", 0x7FFFFFF0))
    source = Ros1IndexedSource(bag, _KeyCounter())
    try:
        with pytest.raises(ReaderError, match=rf"{bag}: a chunk could not be read .*chunk at byte {first.chunk_pos}"):
            list(source.iter_raw(source.conns))
    finally:
        source.close()


def test_converting_a_ros1_bag_imports_neither_the_ros2_stores_nor_pandas(tmp_path):
    """The import costs this reading path avoids (a fifth of a second each): rosbags' ROS 2 type stores (a ROS 1
    bag embeds its definitions), rosbags' rosbag2 package, OpenCV without copies, pyarrow's dataset layer, and
    pandas, which pyarrow would import to probe arrays (the command line answers the probe first)."""
    code = (
        "import sys\n"
        "from cli.main import main\n"
        "try:\n"
        f"    main(['convert', {str(REAL / 'tilt_laser.bag')!r}, '-o', {str(tmp_path / 'ds')!r}, '-q'])\n"
        "except SystemExit as e:\n"
        "    assert e.code == 0, e.code\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('rosbags.typesys.stores.ros2', 'rosbags.rosbag2',"
        " 'cv2', 'pyarrow.dataset', 'pandas')))\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stderr


def test_after_the_probe_pandas_is_still_there_for_whoever_asks_for_it():
    """skip_pandas_probe only answers pyarrow's look: pandas stays importable, pyarrow converts to it on request,
    and recognises pandas objects again from then on."""
    code = (
        "import importlib.util, sys\n"
        "from huron_data._lazy import skip_pandas_probe\n"
        "skip_pandas_probe()\n"
        "import pyarrow as pa\n"
        "pa.array([1, 2])\n"
        "probed = 'pandas' in sys.modules\n"
        "if importlib.util.find_spec('pandas') is None:\n"
        "    print(probed, 'no pandas')\n"
        "else:\n"
        "    df = pa.table({'a': [1, 2]}).to_pandas()\n"
        "    import pandas as pd\n"
        "    cat = pa.array(pd.Series(['x'], dtype='category'))\n"
        "    print(probed, type(df).__name__, pa.types.is_dictionary(cat.type))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    line = out.stdout.strip().splitlines()[-1]
    assert line in ("False no pandas", "False DataFrame True"), line
