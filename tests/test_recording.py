"""Crash-safe bags without ROS: metadata current after every flush, and a killed writer's bag
(copied while open: what SIGKILL leaves on disk) repaired into one every reader opens."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from hybrid_em_ros.recording import BagError, flush, readable, repair_bag
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hybrid_em_flight import bag_repair

STORE = get_typestore(Stores.ROS2_JAZZY)
Float64 = STORE.types["std_msgs/msg/Float64"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]


def _write(bag: Path, steps: int, flush_every: int) -> tuple[Writer, list[float]]:
    """An open writer with ``steps`` Float64 and Header messages, flushed every few steps;
    returns the values flushed (what must survive a crash)."""
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    value_conn = writer.add_connection("/value", "std_msgs/msg/Float64", typestore=STORE)
    header_conn = writer.add_connection("/header", "std_msgs/msg/Header", typestore=STORE)
    flushed: list[float] = []
    pending: list[float] = []
    for k in range(steps):
        v = 0.5 * k
        writer.write(value_conn, 1_000 + k, STORE.serialize_cdr(Float64(data=v),
                                                                 "std_msgs/msg/Float64"))
        writer.write(header_conn, 1_000 + k, STORE.serialize_cdr(
            Header(stamp=Time(sec=k, nanosec=0), frame_id=f"step{k}"), "std_msgs/msg/Header"))
        pending.append(v)
        if (k + 1) % flush_every == 0:
            flush(writer)
            flushed += pending
            pending = []
    return writer, flushed


def _values(bag: Path) -> list[float]:
    with AnyReader([bag]) as reader:
        return [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                if c.topic == "/value"]


def _crash_copy(bag: Path, dest: Path) -> Path:
    """The bag as it is on disk now, the writer still open (what a SIGKILL leaves)."""
    shutil.copytree(bag, dest)
    return dest


def test_metadata_is_current_after_each_flush(tmp_path: Path) -> None:
    writer, flushed = _write(tmp_path / "bag", steps=7, flush_every=3)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    # Counted when written; the file holds them from the flush on (6 of the 7 here).
    assert len(flushed) == 6 and counts == {"/value": 6, "/header": 6}
    assert info["relative_file_paths"] == ["bag.mcap"] and info["version"] == 9
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
               for t in info["topics_with_message_count"])
    writer.close()
    assert _values(tmp_path / "bag") == [0.5 * k for k in range(7)]


def test_killed_writer_bag_is_repaired_losing_only_the_unflushed_tail(tmp_path: Path) -> None:
    writer, flushed = _write(tmp_path / "live", steps=20, flush_every=4)
    writer.write(writer.connections[0], 9_999, STORE.serialize_cdr(Float64(data=-1.0),
                                                                    "std_msgs/msg/Float64"))
    broken = _crash_copy(tmp_path / "live", tmp_path / "broken")
    writer.close()
    assert readable(broken) is None  # no footer: rosbags cannot open it as it is

    report = repair_bag(broken)
    assert report.repaired and report.backup is not None and report.backup.is_file()
    assert report.messages == {"/value": 20, "/header": 20}
    assert _values(broken) == flushed == [0.5 * k for k in range(20)]
    with AnyReader([broken]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert by_topic["/header"].digest == STORE.hash_rihs01("std_msgs/msg/Header")
        headers = [reader.deserialize(raw, c.msgtype).frame_id
                   for c, _, raw in reader.messages() if c.topic == "/header"]
    assert headers == [f"step{k}" for k in range(20)]
    again = repair_bag(broken)  # readable now: left as it is
    assert not again.repaired and again.messages == {"/value": 20, "/header": 20}


def test_truncated_chunk_is_dropped_whole(tmp_path: Path) -> None:
    """A crash in the middle of writing a chunk: the complete chunks before it survive."""
    writer, flushed = _write(tmp_path / "live", steps=8, flush_every=4)
    size = (tmp_path / "live" / "live.mcap").stat().st_size
    conn = writer.connections[0]
    for k in range(3):
        writer.write(conn, 5_000 + k, STORE.serialize_cdr(Float64(data=-1.0),
                                                          "std_msgs/msg/Float64"))
    flush(writer)
    broken = _crash_copy(tmp_path / "live", tmp_path / "broken")
    writer.close()
    mcap = broken / "live.mcap"
    mcap.write_bytes(mcap.read_bytes()[:size + 30])  # cut into the third chunk
    report = repair_bag(broken)
    assert report.repaired and report.lost_bytes == 30
    assert _values(broken) == flushed == [0.5 * k for k in range(8)]


def test_repair_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    writer, _ = _write(tmp_path / "live", steps=4, flush_every=2)
    broken = _crash_copy(tmp_path / "live", tmp_path / "broken")
    writer.close()
    assert bag_repair.main([str(broken)]) == 0
    assert "repaired, 8 messages recovered" in capsys.readouterr().out
    assert bag_repair.main([str(tmp_path / "nope")]) == 2
    assert "not a bag directory" in capsys.readouterr().err
    with pytest.raises(BagError, match="not a bag directory"):
        repair_bag(tmp_path / "nope")


def _chunks(data: bytes) -> list[int]:
    """Offsets of the MCAP chunk records (opcode 0x06) of a rosbags-written file."""
    import struct

    out, at = [], 8  # past the magic
    while at + 9 <= len(data):
        op, length = data[at], struct.unpack_from("<Q", data, at + 1)[0]
        if op == 0x06:
            out.append(at)
        at += 9 + length
    return out


def test_repair_drops_and_reports_a_chunk_whose_crc_does_not_check(tmp_path: Path) -> None:
    """A flipped byte in a chunk with a CRC: the chunk is dropped and named, not kept quietly;
    chunks without a CRC (what rosbags writes) are reported as unchecked."""
    import struct
    import zlib

    writer, flushed = _write(tmp_path / "live", steps=12, flush_every=4)
    broken = _crash_copy(tmp_path / "live", tmp_path / "broken")
    writer.close()
    mcap = broken / "live.mcap"
    data = bytearray(mcap.read_bytes())
    offsets = _chunks(bytes(data))
    assert len(offsets) == 3
    # Give every chunk its CRC (start, end, size: 3 x 8 bytes after the record header), then
    # flip one byte of the second chunk's payload.
    for at in offsets:
        size = struct.unpack_from("<Q", data, at + 9 + 16)[0]
        crc_at = at + 9 + 24
        # records: uncompressed_crc (4), compression string (4 + n), records length (8), data
        n = struct.unpack_from("<I", data, crc_at + 4)[0]
        start = crc_at + 4 + 4 + n + 8
        struct.pack_into("<I", data, crc_at, zlib.crc32(bytes(data[start:start + size])))
    i = data.find(b"step5", offsets[1])
    data[i + 4] ^= 0x01  # step5 -> step4
    mcap.write_bytes(bytes(data))

    report = repair_bag(broken)
    assert report.repaired and len(report.bad_records) == 1
    assert "CRC" in report.bad_records[0] and "corrupt record(s) dropped" in report.summary()
    assert _values(broken) == [0.5 * k for k in (0, 1, 2, 3, 8, 9, 10, 11)]  # chunk 2 gone

    plain = tmp_path / "plain"
    writer, _ = _write(tmp_path / "live2", steps=4, flush_every=2)
    _crash_copy(tmp_path / "live2", plain)
    writer.close()
    unchecked = repair_bag(plain)
    assert unchecked.unchecked_chunks == 2 and "carry no CRC" in unchecked.summary()
