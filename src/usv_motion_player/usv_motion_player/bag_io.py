"""rosbag2 / mcap reading and writing, with the ROS 2 message-definition text every channel needs.

A *bag* here is either a rosbag2 directory (``metadata.yaml`` beside one or more ``.mcap`` files, as
``ros2 bag record -s mcap`` writes it) or a bare ``.mcap`` file. Messages are CDR bytes, deserialized by rclpy's
C type support (fast); a message written as an object is serialized by rclpy and then re-encoded from the
channel's own schema text by mcap_ros2's CDR encoder, because Fast CDR leaves alignment padding uninitialised (heap
bytes): the same message would not give the same bytes twice, the re-encoded one does (zeros in the padding). The
schema text stored with each channel is the full ``ros2msg`` definition (see `message_definition`), so Foxglove,
``ros2 bag play`` and the ``mcap_ros2`` decoder can read the files without this package.

Every problem is raised as `BagError` with one line naming the file (and topic) and what to do.
No rclpy *node* is involved: this is a pure core usable from tests, tools and the nodes alike.
"""
from __future__ import annotations

import copy
import importlib
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import yaml

from ._msg_texts import DEFINITIONS, TYPE_HASHES

MCAP_MAGIC = b"\x89MCAP0\r\n"
SEPARATOR = "=" * 80
PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}
# What rosbag2 writes for a reliable, volatile, keep-last publisher (the QoS of docs/interfaces.md):
# `ros2 bag play` re-offers it, so the replay matches the live system.
_INF = {"sec": 9223372036, "nsec": 854775807}
DEFAULT_QOS = {
    "history": "keep_last", "depth": 1000, "reliability": "reliable", "durability": "volatile",
    "deadline": dict(_INF), "lifespan": dict(_INF), "liveliness": "automatic",
    "liveliness_lease_duration": dict(_INF), "avoid_ros_namespace_conventions": False,
}


class BagError(Exception):
    """A bag that cannot be read or written; the message is one line naming file, topic and a remedy."""


# --------------------------------------------------------------------------------------------
# Type names, classes and definitions
# --------------------------------------------------------------------------------------------


def short_type(type_name: str) -> str:
    """'geometry_msgs/msg/PoseStamped' or 'geometry_msgs/PoseStamped' -> 'geometry_msgs/PoseStamped'."""
    parts = type_name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0] + "/" + parts[2]
    if len(parts) == 2:
        return type_name.strip()
    raise BagError(f"'{type_name}' is not a ROS message type name (expected pkg/msg/Type)")


def full_type(type_name: str) -> str:
    """The rosbag2 spelling: 'pkg/msg/Type'."""
    pkg, name = short_type(type_name).split("/")
    return f"{pkg}/msg/{name}"


def message_class(type_name: str):
    """The rclpy message class of a type name, or BagError if no such interface is installed."""
    pkg, name = short_type(type_name).split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type '{type_name}' is not installed (no Python module {pkg}.msg.{name})") from None


def _msg_text(short: str) -> str:
    text = DEFINITIONS.get(short)
    if text is not None:
        return text
    # Types outside the embedded set: use the interface package's installed .msg file if there is one.
    pkg, name = short.split("/")
    for prefix in {sys.prefix, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)[0]}:
        if prefix:
            p = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
            if p.is_file():
                return p.read_text()
    raise BagError(f"no message definition known for '{short}' (not embedded, no {pkg}/msg/{name}.msg installed)")


def _dependencies(short: str, text: str) -> list[str]:
    pkg = short.split("/")[0]
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        ftype = re.sub(r"\[.*\]$", "", ftype)
        ftype = re.sub(r"<=\d+$", "", ftype)
        if ftype in PRIMITIVES:
            continue
        dep = ftype if "/" in ftype else f"{pkg}/{ftype}"
        dep = short_type(dep)
        if dep not in deps:
            deps.append(dep)
    return deps


def message_definition(type_name: str) -> str:
    """Full ros2msg schema text: the type's .msg text, then each dependency once after a line of 80 '='.

    The layout is rosbag2's (``MSG: pkg/Type`` headers, breadth-first, no duplicates).
    """
    root = short_type(type_name)
    parts = [_msg_text(root)]
    seen = {root}
    queue = _dependencies(root, parts[0])
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(dep)
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{text}")
        queue.extend(d for d in _dependencies(dep, text) if d not in seen)
    return "\n".join(p if p.endswith("\n") else p + "\n" for p in parts)


def type_hash(type_name: str) -> str:
    """RIHS01 hash of the type (as rosbag2 stores it), '' when not known."""
    return TYPE_HASHES.get(short_type(type_name), "")


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


class BagWriter:
    """Write a rosbag2 directory (metadata.yaml + one .mcap) or, if ``path`` ends in .mcap, a bare file.

    Messages are rclpy message objects or already-serialized CDR bytes. Chunks are zstd-compressed;
    the output is a function of the messages only (no wall-clock stamps), so the same input gives
    byte-identical files.
    """

    def __init__(self, path: str | os.PathLike, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.is_dir = self.path.suffix != ".mcap"
        try:
            if self.is_dir:
                self.path.mkdir(parents=True, exist_ok=True)
                for old in self.path.glob("*.mcap"):
                    old.unlink()
                self.mcap_path = self.path / f"{self.path.name}_0.mcap"
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.mcap_path = self.path
            self._stream = open(self.mcap_path, "wb")
        except OSError as e:
            raise BagError(f"{self.path}: cannot write bag ({e.strerror})") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="usv_motion_player")
        self._channels: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._qos: dict[str, dict] = {}  # offered QoS per topic, as metadata.yaml and the channel record say
        self._schemas: dict[str, tuple[str, str]] = {}  # topic -> (type, schema text), for the re-encoding
        self._encoders: dict[str, tuple] = {}
        self._t0: int | None = None
        self._t1: int | None = None
        self.compression = compression

    def add_topic(self, topic: str, type_name: str, durability: str = "volatile", definition: str | None = None) -> None:
        """Register a topic; durability is the offered QoS written into its metadata (what a replay offers);
        definition: the ros2msg schema text, for a type whose interface package is not installed."""
        if topic in self._channels:
            return
        short = short_type(type_name)
        text = definition if definition is not None else message_definition(short)
        schema_id = self._writer.register_schema(name=full_type(short), encoding="ros2msg", data=text.encode())
        self._schemas[topic] = (full_type(short), text)
        self._qos[topic] = {**DEFAULT_QOS, "durability": durability}
        qos_yaml = yaml.safe_dump([self._qos[topic]], sort_keys=False)
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash(short)},
        )
        self._types[topic] = full_type(short)
        self._counts[topic] = 0

    def write(self, topic: str, log_time_ns: int, msg, type_name: str | None = None) -> None:
        """Append one message (object or CDR bytes) logged at ``log_time_ns``."""
        if topic not in self._channels:
            if type_name is None:
                if isinstance(msg, (bytes, bytearray, memoryview)):
                    raise BagError(f"{self.mcap_path}: topic '{topic}': bytes given before its type is known")
                type_name = f"{type(msg).__module__.split('.')[0]}/{type(msg).__name__}"
            self.add_topic(topic, type_name)
        if not isinstance(msg, (bytes, bytearray, memoryview)):
            msg = self._serialize(topic, msg)
        t = int(log_time_ns)
        self._writer.add_message(self._channels[topic], log_time=t, data=bytes(msg), publish_time=t)
        self._counts[topic] += 1
        self._t0 = t if self._t0 is None else min(self._t0, t)
        self._t1 = t if self._t1 is None else max(self._t1, t)

    def _serialize(self, topic: str, msg) -> bytes:
        """rclpy's CDR bytes of msg, decoded and encoded again by mcap_ros2 (see the module doc): the same bytes
        for the same message. mcap_ros2's own Writer and DecoderFactory build their coders with these functions."""
        from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
        from rclpy.serialization import serialize_message

        coders = self._encoders.get(topic)
        if coders is None:
            name, text = self._schemas[topic]
            coders = self._encoders[topic] = (generate_dynamic(name, text)[name], serialize_dynamic(name, text)[name])
        decode, encode = coders
        return bytes(encode(decode(serialize_message(msg))))

    def close(self) -> None:
        if self._writer is None:
            return
        self._writer.finish()
        self._stream.close()
        self._writer = None
        if self.is_dir:
            self._write_metadata()

    def _write_metadata(self) -> None:
        t0 = self._t0 or 0
        dur = (self._t1 - self._t0) if self._t0 is not None else 0
        total = sum(self._counts.values())
        topics = []
        for topic, n in self._counts.items():
            topics.append({
                "topic_metadata": {
                    "name": topic, "type": self._types[topic], "serialization_format": "cdr",
                    "offered_qos_profiles": [copy.deepcopy(self._qos[topic])],
                    "type_description_hash": type_hash(self._types[topic]),
                },
                "message_count": n,
            })
        meta = {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": dur},
            "starting_time": {"nanoseconds_since_epoch": t0},
            "message_count": total,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [{
                "path": self.mcap_path.name,
                "starting_time": {"nanoseconds_since_epoch": t0},
                "duration": {"nanoseconds": dur},
                "message_count": total,
            }],
            "custom_data": {},
            "ros_distro": "jazzy",
        }}
        with open(self.path / "metadata.yaml", "w") as f:
            yaml.safe_dump(meta, f, sort_keys=False)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


@dataclass
class TopicInfo:
    name: str
    type: str  # 'pkg/msg/Type'
    count: int
    schema_encoding: str = "ros2msg"
    schema_text: str = ""
    files: list = field(default_factory=list)


class BagReader:
    """Read a rosbag2 directory or a bare .mcap: topics, raw CDR messages, decoded messages (log-time order)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"{self.path}: no such file or directory; give a rosbag2 directory or an .mcap file")
        if self.path.is_dir():
            self.mcap_files = self._files_of_dir()
        else:
            self.mcap_files = [self.path]
        self._summaries = {}
        for f in self.mcap_files:
            self._summaries[f] = self._read_summary(f)
        self.topics: dict[str, TopicInfo] = {}
        for f, (schemas, channels, counts) in self._summaries.items():
            for cid, ch in channels.items():
                sch = schemas.get(ch.schema_id)
                info = self.topics.get(ch.topic)
                if info is None:
                    info = self.topics[ch.topic] = TopicInfo(
                        name=ch.topic,
                        type=sch.name if sch is not None else "",
                        count=0,
                        schema_encoding=sch.encoding if sch is not None else "",
                        schema_text=sch.data.decode(errors="replace") if sch is not None else "",
                    )
                info.count += counts.get(cid, 0)
                info.files.append(f)

    def _files_of_dir(self) -> list[Path]:
        meta = self.path / "metadata.yaml"
        files: list[Path] = []
        if meta.is_file():
            try:
                info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
                if info.get("storage_identifier", "mcap") != "mcap":
                    raise BagError(f"{meta}: storage '{info.get('storage_identifier')}' is not mcap; "
                                   "convert it with `ros2 bag convert`")
                files = [self.path / p for p in info.get("relative_file_paths", [])]
            except BagError:
                raise
            except Exception:
                raise BagError(f"{meta}: not a rosbag2 metadata file; fix or delete it") from None
            missing = [p for p in files if not p.is_file()]
            if missing:
                raise BagError(f"{missing[0]}: listed in metadata.yaml but missing")
        if not files:
            files = sorted(self.path.glob("*.mcap"))
        if not files:
            raise BagError(f"{self.path}: directory holds no .mcap file; give a rosbag2 mcap bag")
        return files

    @staticmethod
    def _read_summary(f: Path):
        from mcap.reader import NonSeekingReader, SeekingReader

        try:
            with open(f, "rb") as s:
                head = s.read(8)
                if head != MCAP_MAGIC:
                    raise BagError(f"{f}: not an mcap file (bad magic); give a rosbag2 mcap bag or .mcap file")
                s.seek(0)
                summary = SeekingReader(s).get_summary()
                if summary is not None and summary.statistics is not None:
                    counts = dict(summary.statistics.channel_message_counts)
                    return dict(summary.schemas), dict(summary.channels), counts
                # No summary section: stream the whole file once (also detects truncation).
                s.seek(0)
                schemas, channels, counts = {}, {}, {}
                for sch, ch, msg in NonSeekingReader(s).iter_messages():
                    channels[ch.id] = ch
                    if sch is not None:
                        schemas[sch.id] = sch
                    counts[ch.id] = counts.get(ch.id, 0) + 1
                return schemas, channels, counts
        except BagError:
            raise
        except OSError as e:
            raise BagError(f"{f}: cannot read ({e.strerror})") from None
        except Exception as e:
            raise BagError(f"{f}: truncated or corrupt mcap ({type(e).__name__}); "
                           "re-record it or repair it with `mcap recover`") from None

    def type_of(self, topic: str) -> str:
        return self.topics[topic].type

    def raw_messages(self, topics: Iterable[str] | None = None,
                     log_time_order: bool = True) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, type, log_time_ns, cdr bytes) in log-time order over all files."""
        from mcap.reader import SeekingReader

        wanted = None if topics is None else list(topics)
        for f in self.mcap_files:
            try:
                with open(f, "rb") as s:
                    reader = SeekingReader(s)
                    for sch, ch, msg in reader.iter_messages(topics=wanted, log_time_order=log_time_order):
                        yield ch.topic, self.topics[ch.topic].type, msg.log_time, msg.data
            except BagError:
                raise
            except Exception as e:
                raise BagError(f"{f}: truncated or corrupt mcap while reading ({type(e).__name__}); "
                               "repair it with `mcap recover`") from None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, object, int]]:
        """(topic, decoded rclpy message, log_time_ns) in log-time order."""
        from rclpy.serialization import deserialize_message

        classes = {}
        for topic, tname, t, data in self.raw_messages(topics):
            cls = classes.get(topic)
            if cls is None:
                cls = classes[topic] = message_class(tname)
            try:
                yield topic, deserialize_message(data, cls), t
            except Exception:
                raise BagError(f"{self.path}: topic '{topic}': a message does not decode as {tname}") from None

    def raw_by_topic(self, topics: Iterable[str]) -> dict[str, tuple[list[int], list[bytes]]]:
        """All messages of some topics at once: {topic: (log_times_ns, cdr_bytes)}."""
        out = {t: ([], []) for t in topics}
        for topic, _, t, data in self.raw_messages(list(out), log_time_order=False):
            out[topic][0].append(t)
            out[topic][1].append(data)
        for topic, (ts, ds) in out.items():  # file order is usually time order; make sure
            if any(b < a for a, b in zip(ts, ts[1:])):
                order = sorted(range(len(ts)), key=ts.__getitem__)
                out[topic] = ([ts[i] for i in order], [ds[i] for i in order])
        return out


def open_bag(path: str | os.PathLike) -> BagReader:
    return BagReader(path)


def decode_with_mcap_ros2(path: str | os.PathLike, limit_per_topic: int = 3) -> dict[str, list]:
    """Decode the first messages of each channel with mcap_ros2's own decoder (from the stored schema text).

    This is what Foxglove and other non-ROS tools do, so it proves the schemas are complete.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    reader_path = BagReader(path).mcap_files
    for f in reader_path:
        with open(f, "rb") as s:
            reader = make_reader(s, decoder_factories=[DecoderFactory()])
            for sch, ch, msg, dec in reader.iter_decoded_messages():
                lst = out.setdefault(ch.topic, [])
                if len(lst) < limit_per_topic:
                    lst.append(dec)
    return out


__all__ = [
    "BagError", "BagReader", "BagWriter", "TopicInfo", "open_bag", "message_definition", "type_hash",
    "message_class", "short_type", "full_type", "decode_with_mcap_ros2", "DEFAULT_QOS",
]
