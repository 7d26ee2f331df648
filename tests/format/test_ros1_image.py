"""The ROS 1 CompressedImage codec: what it writes is what rosbags writes, and it reads back what it wrote."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores

from huron_data.errors import ConvertError
from huron_data.format.ros1_image import Ros1CompressedImage
from huron_data.readers import shipped_typestore

JPEG = b"\xff\xd8" + bytes(range(200)) + b"\xff\xd9"
STAMP = 1_700_000_123_456_789_012


def test_write_equals_the_rosbags_serialization_and_reads_back():
    raw, offset = Ros1CompressedImage.write(STAMP, "theta_link", "jpeg", JPEG, seq=7)
    ts = shipped_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    header = t["std_msgs/msg/Header"](
        seq=7, stamp=t["builtin_interfaces/msg/Time"](sec=STAMP // 10**9, nanosec=STAMP % 10**9), frame_id="theta_link"
    )
    msg = t["sensor_msgs/msg/CompressedImage"](header=header, format="jpeg", data=np.frombuffer(JPEG, np.uint8))
    assert raw == bytes(ts.serialize_ros1(msg, "sensor_msgs/msg/CompressedImage"))
    image = Ros1CompressedImage.read(raw)
    assert (image.seq, image.stamp_ns, image.frame_id, image.format) == (7, STAMP, "theta_link", "jpeg")
    assert (image.data_offset, image.data_length) == (offset, len(JPEG))
    assert raw[image.data_offset : image.data_offset + image.data_length] == JPEG
    assert Ros1CompressedImage.read(memoryview(raw)) == image


@pytest.mark.parametrize("cut", [3, 20, -1])
def test_malformed_messages_are_convert_errors(cut):
    raw, _ = Ros1CompressedImage.write(STAMP, "theta_link", "jpeg", JPEG)
    with pytest.raises(ConvertError, match="malformed CompressedImage"):
        Ros1CompressedImage.read(raw[:cut])
