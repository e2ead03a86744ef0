"""Crash-safe rosbag2 recording: metadata kept current while a bag is written, and the repair of
a bag whose writer was killed (the analog of ``ros2 bag reindex``).

A rosbag2 MCAP bag is readable only once its writer closed it: ``metadata.yaml`` and the MCAP
summary and footer are written at the end. A recorder killed mid-flight (SIGKILL, power loss)
leaves MCAP records up to its last flush and no footer. So the recorder writes
:func:`write_metadata` after every flush (what the bag would say if closed now), and
:func:`repair_bag` reads the records that made it to disk — schemas, channels (with their offered
QoS) and messages, up to the first truncated record — and writes them into a new, closed bag
that rosbags' ``AnyReader`` and every MCAP reader open. The broken file is kept beside it.

ROS-free: only the ``rosbags`` and ``mcap`` libraries (imported when used).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class BagError(ValueError):
    """A bag that cannot be read or repaired; the message names the path and the reason."""


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` found and did."""

    path: Path
    repaired: bool
    """False when the bag was readable already (nothing changed)."""
    messages: dict[str, int] = field(default_factory=dict)
    """Messages per topic in the (repaired) bag."""
    lost_bytes: int = 0
    """Bytes of the broken file after the last complete record (the unflushed tail)."""
    backup: Path | None = None
    """Where the original, footer-less MCAP file was kept."""
    bad_records: tuple[str, ...] = ()
    """The records dropped because their CRC or size does not check (one line each)."""
    unchecked_chunks: int = 0
    """Chunks kept without a CRC to check them by (rosbags' writer records none)."""

    def summary(self) -> str:
        counts = ", ".join(f"{t} {n}" for t, n in sorted(self.messages.items()))
        if not self.repaired:
            return f"{self.path}: readable, nothing to repair ({counts})"
        bad = (f"; {len(self.bad_records)} corrupt record(s) dropped: "
               + "; ".join(self.bad_records)) if self.bad_records else ""
        unchecked = (f"; {self.unchecked_chunks} chunk(s) carry no CRC, their bytes are not "
                     "checked") if self.unchecked_chunks else ""
        return (f"{self.path}: repaired, {sum(self.messages.values())} messages recovered "
                f"({counts}); {self.lost_bytes} bytes of an incomplete record dropped{bad}"
                f"{unchecked}; original kept as {self.backup}")


def flush(writer: Any, metadata: bool = True) -> None:
    """Push everything a rosbags ``Writer`` wrote so far to disk (rosbags buffers up to 1 MiB
    per MCAP chunk) and, with ``metadata``, bring ``metadata.yaml`` up to date (a few ms: the
    repair does not need it, so a writer flushing often may refresh it less often)."""
    storage = writer.storage
    if storage is None:
        return
    if hasattr(storage, "close_chunk"):  # MCAP: close the pending chunk if it holds messages
        if storage.chunk.msgs:
            storage.close_chunk()
            storage.bio.flush()
    elif hasattr(storage, "conn"):  # sqlite3
        storage.conn.commit()
    if metadata:
        write_metadata(writer)


def write_metadata(writer: Any) -> None:
    """Write ``metadata.yaml`` for what a rosbags ``Writer`` (open, MCAP) has written so far.

    The same document rosbags writes on close, so a reader sees the topics, types, hashes,
    offered QoS and counts up to the last flush; replaced atomically.
    """
    import yaml
    from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9

    storage = writer.storage
    if storage is None:
        return
    dump_qos = dump_qos_v9 if writer.version >= 9 else dump_qos_v8
    count = sum(writer.counts.values())
    start = writer.min_timestamp if count else 0
    duration = max(0, writer.max_timestamp - writer.min_timestamp) if count else 0
    info = {
        "version": writer.version,
        "storage_identifier": writer.storage_plugin.name.lower(),
        "relative_file_paths": [storage.path.name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                "serialization_format": c.ext.serialization_format,
                                "offered_qos_profiles": dump_qos(c.ext.offered_qos_profiles),
                                "type_description_hash": c.digest},
             "message_count": writer.counts[c.id]}
            for c in writer.connections],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": storage.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": writer.custom_data or None,
        "ros_distro": "rosbags",
    }
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's when there
    text = yaml.dump({"rosbag2_bagfile_information": info}, Dumper=dumper,
                     default_flow_style=False, sort_keys=False)
    tmp = writer.metapath.with_suffix(".yaml.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(writer.metapath)


def readable(path: Path) -> dict[str, int] | None:
    """Messages per topic if rosbags opens the bag as it is, else None."""
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([path]) as reader:
            return {c.topic: c.msgcount for c in reader.connections}
    except Exception:  # noqa: BLE001 - any failure to open means: not readable as it is
        return None


@dataclass
class _Recovered:
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    messages: list[Any] = field(default_factory=list)
    good_bytes: int = 0
    bad: list[str] = field(default_factory=list)
    """Chunks whose CRC or size does not check, dropped (one line each)."""
    unchecked: int = 0
    """Chunks without a CRC (0: the writer recorded none), whose bytes cannot be checked."""


def _chunk_problem(chunk: Any) -> str:
    """Why a chunk's data cannot be trusted ('' if its size and CRC check)."""
    import zlib

    if len(chunk.data) != chunk.uncompressed_size:
        return f"size {len(chunk.data)} bytes, its header says {chunk.uncompressed_size}"
    if chunk.uncompressed_crc and zlib.crc32(chunk.data) != chunk.uncompressed_crc:
        return (f"CRC {zlib.crc32(chunk.data):#010x}, its header says "
                f"{chunk.uncompressed_crc:#010x}")
    return ""


def _scan(mcap_file: Path) -> _Recovered:
    """Every complete record of an MCAP file, in order, up to the first incomplete one."""
    from mcap.data_stream import EndOfFile
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader

    out = _Recovered()
    with mcap_file.open("rb") as fh:
        # Chunks whole, so that a truncated chunk is dropped as one (its CRC cannot be checked).
        reader = StreamReader(fh, emit_chunks=True)
        try:
            for record in reader.records:
                problem = _chunk_problem(record) if isinstance(record, Chunk) else ""
                if problem and isinstance(record, Chunk):
                    out.bad.append(f"chunk at byte {out.good_bytes} (messages "
                                   f"{record.message_start_time}-{record.message_end_time} ns):"
                                   f" {problem}")
                elif isinstance(record, Chunk):
                    out.unchecked += not record.uncompressed_crc
                    inner = StreamReader(_chunk_bytes(record), skip_magic=True)
                    try:  # a chunk's records end with its data, not with a footer
                        for r in inner.records:
                            _keep(out, r, Schema, Channel, Message)
                    except EndOfFile:
                        pass
                else:
                    _keep(out, record, Schema, Channel, Message)
                out.good_bytes = fh.tell()
        except Exception:  # noqa: BLE001 - the file ends inside a record: stop there
            pass
    return out


def on_disk(path: str | Path) -> dict[str, int]:
    """Messages per topic in the complete records of a bag's MCAP file as it is on disk now
    (what a repair would recover), even while its writer is still open."""
    files = sorted(Path(path).glob("*.mcap"))
    if len(files) != 1:
        return {}
    found = _scan(files[0])
    counts: dict[str, int] = {}
    for m in found.messages:
        ch = found.channels.get(m.channel_id)
        if ch is not None:
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
    return counts


def _chunk_bytes(chunk: Any) -> Any:
    from io import BytesIO

    if chunk.compression not in ("", None):
        raise BagError(f"compressed chunks ({chunk.compression}) are not supported")
    return BytesIO(chunk.data)


def _keep(out: _Recovered, record: Any, schema: type[Any], channel: type[Any],
          message: type[Any]) -> None:
    if isinstance(record, schema):
        out.schemas[record.id] = record
    elif isinstance(record, channel):
        out.channels[record.id] = record
    elif isinstance(record, message):
        out.messages.append(record)


def repair_bag(path: str | Path) -> RepairReport:
    """Make a bag whose writer died readable again; a readable bag is left as it is."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    counts = readable(bag)
    files = sorted(bag.glob("*.mcap"))
    if counts is not None and (len(files) != 1 or not _scan(files[0]).bad):
        return RepairReport(bag, False, counts)
    if len(files) != 1:
        raise BagError(f"{bag}: expected one .mcap file, found {len(files)}")
    found = _scan(files[0])
    if not found.channels:
        raise BagError(f"{bag}: no complete channel record: nothing to recover")

    store = get_typestore(Stores.ROS2_JAZZY)
    for s in found.schemas.values():
        if s.encoding != "ros2msg":
            raise BagError(f"{bag}: schema {s.name!r} has encoding {s.encoding!r}, not ros2msg")
        store.register(get_types_from_msg(s.data.decode("utf-8"), s.name))

    size = files[0].stat().st_size
    # The new bag is written beside the broken one under the same name, then moved in.
    work = bag.parent / f".{bag.name}.repair"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    fixed = work / bag.name
    writer = Writer(fixed, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns: dict[int, Any] = {}
    for cid, ch in sorted(found.channels.items()):
        schema = found.schemas.get(ch.schema_id)
        if schema is None:
            continue  # its schema was in the lost tail: its messages cannot be decoded
        qos = parse_qos(ch.metadata.get("offered_qos_profiles", "[]"))
        msgdef, _ = store.generate_msgdef(schema.name, ros_version=2)
        conns[cid] = writer.add_connection(ch.topic, schema.name, msgdef=msgdef,
                                           rihs01=store.hash_rihs01(schema.name),
                                           serialization_format=ch.message_encoding,
                                           offered_qos_profiles=qos)
    kept: dict[str, int] = {}
    for m in found.messages:
        conn = conns.get(m.channel_id)
        if conn is None:
            continue
        writer.write(conn, m.log_time, m.data)
        kept[conn.topic] = kept.get(conn.topic, 0) + 1
    writer.close()

    new_file = fixed / f"{bag.name}.mcap"  # rosbags names the file after the directory
    backup = files[0].with_name(files[0].name + ".broken")
    files[0].replace(backup)
    new_file.replace(bag / new_file.name)
    (fixed / "metadata.yaml").replace(bag / "metadata.yaml")
    shutil.rmtree(work)
    return RepairReport(bag, True, kept, size - found.good_bytes, backup, tuple(found.bad),
                        found.unchecked)


def repair_summary(bag: Path) -> dict[str, Any]:
    """:func:`repair_bag` of a killed recorder's bag, as the flight summary's ``repairs`` entry
    (an unrepairable bag gives its error instead of raising)."""
    try:
        report = repair_bag(bag)
    except BagError as exc:
        return {"bag": str(bag), "repaired": False, "error": str(exc)}
    return {"bag": str(bag), "repaired": report.repaired, "messages": report.messages,
            "lost_bytes": report.lost_bytes, "corrupt_records": list(report.bad_records),
            "chunks_without_crc": report.unchecked_chunks,
            "backup": None if report.backup is None else str(report.backup)}
