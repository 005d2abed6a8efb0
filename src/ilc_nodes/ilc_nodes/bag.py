"""rosbag2-compatible MCAP bags, ROS-free: writer, tolerant reader, reindex.

A bag is a directory holding ``<name>_0.mcap`` and ``metadata.yaml`` (rosbag2 version 9,
storage ``mcap``). The MCAP file has profile ``ros2``, schemas in encoding ``ros2msg`` with
the full message definition including every dependency (rosbag2's concatenated format:
the message's own text, then a ``====...`` line, ``MSG: pkg/Name`` and its text, for each
nested type), channels with message encoding ``cdr`` and ``offered_qos_profiles`` metadata,
and messages in zstd (or lz4) compressed chunks.

Durability: ``BagWriter.flush()`` closes the open chunk and hands it to the OS, and rewrites
``metadata.yaml`` (atomic rename) with the counts so far. After SIGKILL the file holds every
chunk written before; ``read_messages`` reads it up to the last complete chunk, and
``reindex`` (the local ``ros2 bag reindex``) rewrites it with a summary and footer so that
strict readers (rosbags, ros2 bag) accept it.

Write errors (a full or failing disk): every write goes to the file whole or raises. On the
first OSError the writer truncates the file to the end of the last chunk whose metadata.yaml
was written too, closes it and raises ``BagWriteError`` with the count of messages lost; the
bag then reads back (``read_bag``) exactly as metadata.yaml describes it, and ``close`` does
nothing more.
"""

from __future__ import annotations

import os
import pathlib
import re
import struct
import threading
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import yaml
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader, breakup_chunk

SEPARATOR = "=" * 80
BUILTIN_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
                 "uint32", "int64", "uint64", "string", "wstring"}
MCAP_MAGIC = b"\x89MCAP0\r\n"  # MCAP spec: the first (and last) 8 bytes of a file
COMPRESSION = ("zstd", "lz4", "none")
# zstd level -1, 4 MiB window, long-distance matching: the reference and input repeat from trial
# to trial, and LDM finds them. Measured on 2-trial chunks of 100 000-sample Trials with noisy
# outputs (bench_logger's data): 490 MB per CPU second at ratio 0.52, against 320 at 0.48 for
# level 1 with LDM and 370 at 0.69 for level 1 without; the logger's throughput target comes
# first. Standard zstd frames: every reader decodes them.
ZSTD_PARAMS = zstandard.ZstdCompressionParameters.from_level(-1, window_log=22, enable_ldm=True)
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # MCAP Message record: opcode, length, channel, sequence, log, publish
_CHUNK_HEADER = struct.Struct("<BQQQQI")  # MCAP Chunk record: opcode, length, start, end, uncompressed size, crc


# --- message definitions ----------------------------------------------------------------------
def _msg_file(msgtype: str) -> pathlib.Path:
    pkg, _, name = msgtype.partition("/msg/")
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = pathlib.Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no .msg file for {msgtype} on AMENT_PREFIX_PATH")


def _field_types(text: str, pkg: str) -> list[str]:
    """Nested message types (pkg/msg/Name) used by the fields of a .msg text."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1]:  # constants: "uint8 NAME=1"
            continue
        base = re.sub(r"\[.*?\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in BUILTIN_TYPES or base.startswith("string<=") or base.startswith("wstring<="):
            continue
        if base == "Header":
            base = "std_msgs/Header"
        if "/" not in base:
            base = f"{pkg}/{base}"
        if "/msg/" not in base:
            p, n = base.split("/")
            base = f"{p}/msg/{n}"
        out.append(base)
    return out


def full_definition(msgtype: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``msgtype`` (e.g. ilc_msgs/msg/Trial) with dependencies."""
    main = _msg_file(msgtype).read_text()
    seen, order, stack = {msgtype}, [], [(msgtype, main)]
    while stack:
        mtype, text = stack.pop(0)
        for dep in _field_types(text, mtype.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                dep_text = _msg_file(dep).read_text()
                order.append((dep, dep_text))
                stack.append((dep, dep_text))
    parts = [main.rstrip("\n")]
    for dep, text in order:
        parts.append(f"{SEPARATOR}\nMSG: {dep.replace('/msg/', '/')}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


def qos_yaml(reliability: str = "reliable", durability: str = "volatile", depth: int = 10) -> str:
    """offered_qos_profiles as rosbag2 stores it in MCAP channel metadata (a YAML string)."""
    never = {"sec": 9223372036, "nsec": 854775807}
    return yaml.safe_dump([{"history": "keep_last", "depth": depth, "reliability": reliability,
                            "durability": durability, "deadline": never, "lifespan": never,
                            "liveliness": "automatic", "liveliness_lease_duration": never,
                            "avoid_ros_namespace_conventions": False}], sort_keys=False)


# --- writer ---------------------------------------------------------------------------------
class BagWriteError(OSError):
    """The bag could not be written (e.g. the disk is full); ``lost``: messages not in the bag."""

    def __init__(self, message: str, lost: int):
        super().__init__(message)
        self.lost = lost


class _File:
    """The bag's .mcap file, unbuffered: every ``write`` reaches the OS whole or raises OSError.

    (``os.write`` may write fewer bytes than asked on a nearly full disk; a buffered file would
    keep the rest and write it later, past a truncation.)
    """

    def __init__(self, path: pathlib.Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.position = 0

    def write(self, data) -> int:
        return self.writev([data])

    def writev(self, pieces: list) -> int:
        views = [memoryview(p).cast("B") for p in pieces if len(p)]
        total = sum(map(len, views))
        while views:
            n = os.writev(self.fd, views[:1024])  # IOV_MAX
            while views and n >= len(views[0]):
                n -= len(views.pop(0))
            if n:
                views[0] = views[0][n:]
        self.position += total
        return total

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def fileno(self) -> int:
        return self.fd

    def close(self) -> None:
        os.close(self.fd)

    def truncate_and_close(self, size: int) -> None:
        """Cut the file back to ``size`` bytes and close it, ignoring further OS errors."""
        for step in (lambda: os.ftruncate(self.fd, size), lambda: os.close(self.fd)):
            try:
                step()
            except OSError:
                pass


class _Compressor:
    """One chunk's records (a list of byte strings) -> compressed pieces, in one streaming pass."""

    def __init__(self, compression: str):
        self.name = "" if compression == "none" else compression
        if compression == "zstd":
            self._zstd = zstandard.ZstdCompressor(compression_params=ZSTD_PARAMS)
        elif compression == "lz4":
            import lz4.frame

            self._lz4 = lz4.frame

    def compress(self, pieces: list, size: int) -> list:
        if self.name == "zstd":
            obj = self._zstd.compressobj(size=size)
            return [obj.compress(p) for p in pieces] + [obj.flush()]
        if self.name == "lz4":
            ctx = self._lz4.LZ4FrameCompressor()
            return [ctx.begin(size)] + [ctx.compress(p) for p in pieces] + [ctx.flush()]
        return pieces


class _McapWriter:
    """MCAP writer with the record layout of ``mcap.writer.Writer`` (mcap 1.x, default options:
    chunked, every index, statistics, summary offsets, repeated schemas and channels), made for
    messages of megabytes: a chunk is the list of the messages' own bytes (never copied into a
    buffer), compressed in one streaming pass and written with one ``writev``. Small records are
    serialised by ``mcap.records`` itself. With compression "none" the file is byte-identical to
    mcap's (tests/test_bag.py checks it).
    """

    def __init__(self, fh: _File, chunk_size: int, compression: str):
        self._fh, self._chunk_size = fh, chunk_size
        self._compressor = _Compressor(compression)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._stats = Statistics(attachment_count=0, channel_count=0, channel_message_counts={}, chunk_count=0,
                                 message_count=0, message_end_time=0, message_start_time=0, metadata_count=0,
                                 schema_count=0)
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._pieces: list = []
        self._size = 0
        self._messages = 0
        self._start = self._end = 0
        self._indexes: dict[int, MessageIndex] = {}

    @staticmethod
    def _record(record) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def _append(self, data) -> None:
        self._pieces.append(data)
        self._size += len(data)

    def start(self, profile: str, library: str) -> None:
        self._fh.write(MCAP_MAGIC + self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._stats.schema_count += 1
        self._append(self._record(schema))
        self._flush_if_full()
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels.append(channel)
        self._stats.channel_count += 1
        self._append(self._record(channel))
        self._flush_if_full()
        return channel.id

    def _flush_if_full(self) -> None:
        if self._size > self._chunk_size:
            self.flush()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        st = self._stats
        st.message_start_time = log_time if st.message_count == 0 else min(log_time, st.message_start_time)
        st.message_end_time = max(log_time, st.message_end_time)
        st.channel_message_counts[channel_id] = st.channel_message_counts.get(channel_id, 0) + 1
        st.message_count += 1
        self._start = log_time if self._messages == 0 else min(self._start, log_time)
        self._end = max(self._end, log_time)
        index = self._indexes.setdefault(channel_id, MessageIndex(channel_id=channel_id, records=[]))
        index.records.append((log_time, self._size))
        self._messages += 1
        self._append(_MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                                          publish_time))
        self._append(data)
        self._flush_if_full()

    def flush(self) -> None:
        """Write the open chunk (if it holds a message) and its message indexes."""
        if self._messages == 0:
            return
        self._stats.chunk_count += 1
        crc = 0
        for piece in self._pieces:
            crc = zlib.crc32(piece, crc)
        body = self._compressor.compress(self._pieces, self._size)
        body_size = sum(map(len, body))
        name = self._compressor.name.encode()
        head = _CHUNK_HEADER.pack(Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(name) + 8 + body_size, self._start,
                                  self._end, self._size, crc) + struct.pack("<I", len(name)) + name \
            + struct.pack("<Q", body_size)
        chunk_start = self._fh.tell()
        index_start = chunk_start + len(head) + body_size
        offsets, indexes = {}, b""
        for cid, index in self._indexes.items():
            offsets[cid] = index_start + len(indexes)
            indexes += self._record(index)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._start, message_end_time=self._end, chunk_start_offset=chunk_start,
            chunk_length=len(head) + body_size, message_index_offsets=offsets, message_index_length=len(indexes),
            compression=self._compressor.name, compressed_size=body_size, uncompressed_size=self._size))
        self._fh.writev([head, *body, indexes])
        self._new_chunk()

    def finish(self) -> None:
        """The last chunk, DataEnd, the summary (schemas, channels, statistics, chunk indexes, the
        empty attachment and metadata index groups), summary offsets, footer, magic."""
        self.flush()
        self._fh.write(self._record(DataEnd(data_section_crc=0)))
        summary_start = self._fh.tell()
        groups = [(Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [self._stats]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, [])]
        summary, offsets = b"", []
        for opcode, records in groups:
            data = b"".join(self._record(r) for r in records)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary),
                                         group_length=len(data)))
            summary += data
        offset_start = summary_start + len(summary)
        summary += b"".join(self._record(o) for o in offsets)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start),
                         zlib.crc32(summary))
        footer = Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc)
        self._fh.write(summary + self._record(footer) + MCAP_MAGIC)


class BagWriter:
    """Writes raw CDR messages to a rosbag2-compatible MCAP bag directory.

    Thread-safe: the trial logger registers topics on its executor thread while its writer thread
    writes and flushes; one lock orders them (a channel record always precedes its messages).
    """

    def __init__(self, directory, compression: str = "zstd", chunk_size: int = 4 << 20):
        self.directory = pathlib.Path(directory)
        if self.directory.exists() and any(self.directory.iterdir()):
            raise FileExistsError(f"bag directory {self.directory} exists and is not empty")
        if compression not in COMPRESSION:
            raise ValueError(f"compression must be one of {', '.join(COMPRESSION)}, got {compression!r}")
        self.compression = compression
        self.file_name = f"{self.directory.name}_0.mcap"
        self.path = self.directory / self.file_name
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, dict] = {}  # topic -> {"id", "type", "qos", "count"}
        self._channels: dict[int, dict] = {}
        self.start_ns: int | None = None
        self.end_ns = 0
        self.bytes_written = 0
        self.closed = False
        self.error = ""  # why writing stopped (BagWriteError's message), "" while it works
        self._lock = threading.RLock()
        self._create(chunk_size)
        self._mark_consistent()

    def _create(self, chunk_size: int) -> None:
        """The directory, the .mcap file with its header, metadata.yaml; BagWriteError naming the path."""
        self._fh = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._fh = _File(self.path)
            self._writer = _McapWriter(self._fh, chunk_size, self.compression)
            self._writer.start(profile="ros2", library="ilc_nodes.bag")
            self._write_metadata()
        except OSError as exc:
            if self._fh is not None:
                self._fh.truncate_and_close(0)
            self.closed = True
            raise BagWriteError(f"cannot create bag {self.path}: {exc.strerror or exc}", 0) from None

    def add_topic(self, topic: str, msgtype: str, offered_qos: str | None = None) -> int:
        with self._lock:
            if topic in self.topics:
                return self.topics[topic]["id"]
            if msgtype not in self._schemas:
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=full_definition(msgtype).encode())
            qos = offered_qos if offered_qos is not None else qos_yaml()
            cid = self._writer.register_channel(topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
                                                metadata={"offered_qos_profiles": qos})
            entry = {"id": cid, "type": msgtype, "qos": qos, "count": 0}
            self.topics[topic] = entry
            self._channels[cid] = entry
            return cid

    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Add one message (written out when its chunk is full). Raises BagWriteError."""
        with self._lock:
            self._check_open()
            entry = self._channels[channel_id]
            entry["count"] += 1
            try:
                self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                         publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                         sequence=entry["count"] - 1)
            except OSError as exc:
                raise self._fail(exc) from None
            self.bytes_written += len(data)
            self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
            self.end_ns = max(self.end_ns, log_time_ns)

    @property
    def message_count(self) -> int:
        return sum(t["count"] for t in self.topics.values())

    def flush(self, sync: bool = False) -> None:
        """Close the open chunk, write it out, and update metadata.yaml. Raises BagWriteError."""
        with self._lock:
            self._check_open()
            try:
                self._writer.flush()
                if sync:
                    os.fsync(self._fh.fileno())
                self._write_metadata()
            except OSError as exc:
                raise self._fail(exc) from None
            self._mark_consistent()

    def close(self) -> None:
        """Write the summary and footer, fsync, the final metadata.yaml. Does nothing after a
        write error. Raises BagWriteError if one of these last writes fails."""
        with self._lock:
            if self.closed:
                return
            try:
                self._writer.finish()
                os.fsync(self._fh.fileno())
            except OSError as exc:
                raise self._fail(exc) from None
            self._fh.close()
            self.closed = True
            try:
                self._write_metadata()
            except OSError as exc:  # the .mcap file is complete: keep it, say how to renew metadata.yaml
                self.error = (f"cannot write {self.directory / 'metadata.yaml'}: {exc.strerror or exc}; the .mcap "
                              f"file is complete, `ilc log reindex {self.directory}` rewrites metadata.yaml")
                raise BagWriteError(self.error, 0) from None

    def _check_open(self) -> None:
        if self.closed:
            raise BagWriteError(self.error or f"bag {self.path} is closed", 0)

    def _mark_consistent(self) -> None:
        """The file up to here and metadata.yaml describe the same messages."""
        self._consistent = (self._fh.tell(), {t: e["count"] for t, e in self.topics.items()},
                            self.start_ns, self.end_ns, self.bytes_written)

    def _fail(self, exc: OSError) -> BagWriteError:
        """Back to the last consistent state: file truncated there and closed, counts restored."""
        size, counts, self.start_ns, self.end_ns, self.bytes_written = self._consistent
        lost = 0
        for topic, entry in self.topics.items():
            lost += entry["count"] - counts.get(topic, 0)
            entry["count"] = counts.get(topic, 0)
        if not self.closed:
            self._fh.truncate_and_close(size)
        self.closed = True
        reason = exc.strerror or str(exc)
        self.error = (f"cannot write bag {self.path}: {reason}; the bag keeps the {self.message_count} messages "
                      f"of metadata.yaml")
        return BagWriteError(f"{self.error} ({lost} later message(s) lost)", lost)

    def _write_metadata(self) -> None:
        write_metadata(self.directory, self.file_name, self.start_ns or 0, self.end_ns,
                       [(t, e["type"], e["qos"], e["count"]) for t, e in self.topics.items()])


def write_metadata(directory, file_name: str, start_ns: int, end_ns: int, topics) -> None:
    """Atomically write a rosbag2 (version 9) metadata.yaml; topics: (name, type, qos_yaml, count)."""
    duration = max(0, end_ns - start_ns) if start_ns else 0
    count = sum(t[3] for t in topics)
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": mtype, "serialization_format": "cdr",
                                "offered_qos_profiles": yaml.safe_load(qos) or [], "type_description_hash": ""},
             "message_count": n} for name, mtype, qos, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start_ns},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": {"writer": "ilc_nodes.trial_logger"},
        "ros_distro": "kilted",
    }
    directory = pathlib.Path(directory)
    tmp = directory / ".metadata.yaml.tmp"
    try:
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        os.replace(tmp, directory / "metadata.yaml")
    except OSError:
        tmp.unlink(missing_ok=True)  # the previous metadata.yaml stays in force
        raise


# --- reading ----------------------------------------------------------------------------------
@dataclass
class BagMessage:
    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class ReadResult:
    messages: list[BagMessage]
    schemas: dict[str, str]          # msgtype -> definition text
    topics: dict[str, tuple]         # topic -> (msgtype, qos_yaml)
    complete: bool                   # the file ended with a proper footer
    error: str = ""                  # why reading stopped early (truncated file)


def mcap_path(path) -> pathlib.Path:
    """The .mcap file of a bag directory, of a log directory holding one bag (what `ilc demo`
    leaves: <log>/bag/), or the file itself."""
    path = pathlib.Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.mcap")) or sorted(path.glob("*/*.mcap"))
        if not files:
            raise FileNotFoundError(f"no .mcap file in {path} (nor in a bag directory below it)")
        if len({f.parent for f in files}) > 1:
            raise FileNotFoundError(f"{path} holds several bags; name one: "
                                    f"{', '.join(str(f.parent) for f in files)}")
        return files[0]
    return path


def check_mcap(fh, name) -> int:
    """How many bytes of the MCAP magic the open file ``fh`` holds (8 for any real MCAP file);
    ValueError if it starts otherwise (an empty file or a torn magic is a bag cut short, not a
    foreign file)."""
    head = fh.read(len(MCAP_MAGIC))
    fh.seek(0)
    if not MCAP_MAGIC.startswith(head):
        raise ValueError(f"{name} is not an MCAP file (it starts with {head!r}, an MCAP file with {MCAP_MAGIC!r})")
    return len(head)


def iter_records(path) -> Iterator:
    """MCAP records of a file, chunk contents expanded, stopping quietly at a truncated tail.

    Yields records; the last item may be an ``McapError``/``EOFError`` describing the truncation.
    Raises ValueError for a file that is not MCAP at all.
    """
    file = mcap_path(path)
    with open(file, "rb") as fh:
        n = check_mcap(fh, file)
        if n < len(MCAP_MAGIC):
            yield EOFError(f"only {n} of the {len(MCAP_MAGIC)} bytes of the MCAP magic: nothing was written (yet)")
            return
        reader = StreamReader(fh, skip_magic=False, emit_chunks=True)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    yield from breakup_chunk(record, validate_crc=True)
                else:
                    yield record
        # struct.error: mcap's record parsers on a record cut short (e.g. inside the summary)
        except (McapError, EOFError, ValueError, KeyError, OSError, RuntimeError, struct.error) as exc:
            yield exc


def read_bag(path) -> ReadResult:
    """Every message of a bag up to the last complete chunk (no deserialisation)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[BagMessage] = []
    complete, error = False, ""
    from mcap.records import Footer

    for rec in iter_records(path):
        if isinstance(rec, Exception):
            error = f"{type(rec).__name__}: {rec}" if str(rec) else f"{type(rec).__name__} (the file is cut short)"
            break
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels[rec.channel_id]
            messages.append(BagMessage(ch.topic, schemas[ch.schema_id].name, rec.log_time, rec.publish_time,
                                       bytes(rec.data)))
        elif isinstance(rec, Footer):
            complete = True
    return ReadResult(messages,
                      {s.name: s.data.decode() for s in schemas.values()},
                      {c.topic: (schemas[c.schema_id].name, c.metadata.get("offered_qos_profiles", ""))
                       for c in channels.values()},
                      complete, error)


def reindex(path, compression: str = "zstd") -> ReadResult:
    """Rewrite a bag (e.g. after SIGKILL) from everything readable: summary, footer, metadata.yaml.

    ``path`` is anything ``mcap_path`` accepts. The .mcap file is replaced atomically, and
    metadata.yaml beside it is (re)written for a bag directory (``path`` a directory, or a file
    with a metadata.yaml beside it), never created next to a lone .mcap file. Returns what was
    read (``complete``: whether the file had its footer before).
    """
    src = mcap_path(path)
    directory = src.parent
    result = read_bag(src)
    tmp = src.with_name(src.name + ".reindex")
    if compression not in COMPRESSION:
        raise ValueError(f"compression must be one of {', '.join(COMPRESSION)}, got {compression!r}")
    fh = _File(tmp)
    try:
        w = _McapWriter(fh, 4 << 20, compression)
        w.start(profile="ros2", library="ilc_nodes.bag reindex")
        sids, cids, counts = {}, {}, {}
        for mtype, text in result.schemas.items():
            sids[mtype] = w.register_schema(name=mtype, encoding="ros2msg", data=text.encode())
        for topic, (mtype, qos) in result.topics.items():
            cids[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=sids[mtype],
                                             metadata={"offered_qos_profiles": qos})
            counts[topic] = 0
        for m in result.messages:
            w.add_message(channel_id=cids[m.topic], log_time=m.log_time, data=m.data, publish_time=m.publish_time,
                          sequence=counts[m.topic])
            counts[m.topic] += 1
        w.finish()
        os.fsync(fh.fileno())
    finally:
        fh.close()
    os.replace(tmp, src)
    if not (pathlib.Path(path).is_dir() or (directory / "metadata.yaml").is_file()):
        return result
    times = [m.log_time for m in result.messages]
    write_metadata(directory, src.name, min(times) if times else 0, max(times) if times else 0,
                   [(t, mt, q, counts[t]) for t, (mt, q) in result.topics.items()])
    return result


def is_bag(path) -> bool:
    path = pathlib.Path(path)
    return path.is_dir() and (path / "metadata.yaml").is_file() or path.suffix == ".mcap"


def deserializer():
    """A function (msgtype, data) -> ROS message using rclpy's serialisation (needs the ROS env)."""
    import importlib

    from rclpy.serialization import deserialize_message

    cache: dict[str, type] = {}

    def decode(msgtype: str, data: bytes):
        if msgtype not in cache:
            pkg, kind, name = msgtype.split("/")
            cache[msgtype] = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
        return deserialize_message(data, cache[msgtype])

    return decode


__all__ = ["BagWriter", "BagWriteError", "BagMessage", "ReadResult", "full_definition", "qos_yaml", "read_bag",
           "reindex", "deserializer", "is_bag", "mcap_path", "check_mcap", "write_metadata"]
