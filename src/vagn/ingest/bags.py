"""Open any ROS bag and iterate its messages as rosbags objects.

Storage kinds: ROS1 `.bag` (rosbags' rosbag1 reader), ROS2 bag directories with sqlite3 or mcap
storage and standalone `.db3` / ROS2-profile `.mcap` files (rosbags' rosbag2 reader), and
ROS1-profile `.mcap` files (the mcap reader, decoded with rosbags' ROS1 deserializer).

Messages are deserialized with a typestore built per bag from the definitions the bag carries for
the *used* connections only, falling back to the distro's store (Noetic / Humble) for bags that
carry none. A custom type on a topic we do not read is therefore never parsed or deserialized.
Every failure of the underlying readers on the file's content becomes a one-line `VagnError`.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections import defaultdict
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from vagn.errors import VagnError

ROS1_MAGIC = b"#ROSBAG V"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
IDL_SEPARATOR = "=" * 80 + "\n"

# Types rosbags' Noetic store lacks but every ROS1 robot has (tf2_msgs and the old tf message);
# used for ROS1 data without definitions, and by the bag writer.
ROS1_EXTRA_TYPES = {
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms",
}


@dataclass
class TopicInfo:
    topic: str
    msgtypes: set[str] = field(default_factory=set)
    count: int = 0
    connections: int = 0


@dataclass
class _Conn:
    """One connection, independent of the reader it came from."""

    topic: str
    msgtype: str
    count: int
    msgdef: str  #: "" when the bag carries no definition
    msgdef_kind: str  #: "msg" or "idl"
    handle: Any  #: the reader's own connection object (or the mcap channel id)


def detect_storage(path: Path) -> str:
    """The storage kind of `path`, or a VagnError when it is not a bag we can read."""
    if not path.exists():
        raise VagnError(f"bag not found: {path}")
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise VagnError(f"{path}: a directory but not a ROS2 bag (no metadata.yaml)")
        text = meta.read_text(errors="replace")
        if "storage_identifier: mcap" in text:
            return "ros2-mcap"
        if "storage_identifier: sqlite3" in text:
            return "ros2-sqlite3"
        raise VagnError(f"{meta}: unknown ROS2 storage (only sqlite3 and mcap are supported)")
    with path.open("rb") as f:
        magic = f.read(16)
    if magic.startswith(ROS1_MAGIC):
        version = magic[len(ROS1_MAGIC) :].split(b"\n")[0].decode(errors="replace")
        if version != "2.0":
            raise VagnError(
                f"{path}: ROS1 bag format {version} is not supported (only 2.0); "
                "convert it with `rosbag fix` or `rosbag reindex` from ROS"
            )
        return "ros1"
    if magic.startswith(MCAP_MAGIC):
        return _mcap_profile(path)
    if magic.startswith(SQLITE_MAGIC):
        return "ros2-sqlite3"
    raise VagnError(f"{path}: not a ROS bag or MCAP file")


def _mcap_profile(path: Path) -> str:
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            header = make_reader(f).get_header()
    except Exception as err:  # the mcap reader raises many kinds on bad data
        raise VagnError(f"{path}: corrupted MCAP file ({_describe(err)})") from None
    return "mcap-ros1" if header.profile == "ros1" else "mcap-ros2"


def _describe(err: BaseException) -> str:
    text = " ".join(str(err).split()) or "no detail"
    return f"{type(err).__name__}: {text}"[:200]


def sha256_of(path: Path) -> str:
    """sha256 of a bag file, or of a ROS2 bag directory (its files' names and contents)."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode() + b"\0")
        with file.open("rb") as f:
            while chunk := f.read(1 << 22):
                digest.update(chunk)
    return digest.hexdigest()


class BagFile:
    """An open bag of any supported kind.

    >>> with BagFile(Path("demo.bag")) as bag:
    ...     for topic, msgtype, record_ns, msg in bag.messages({"/scan": {...}}): ...
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.storage = detect_storage(self.path)
        self.ros_version = 1 if self.storage in ("ros1", "mcap-ros1") else 2
        self._reader: Any = None
        self._mcap_file: Any = None
        self._conns: list[_Conn] = []
        self.start_ns = 0
        self.end_ns = 0

    # -- opening -----------------------------------------------------------------------------
    def open(self) -> BagFile:
        try:
            if self.storage == "mcap-ros1":
                self._open_mcap_ros1()
            else:
                self._open_rosbags()
        except VagnError:
            self.close()
            raise
        except Exception as err:
            self.close()
            raise VagnError(self._corrupt_message(err)) from None
        return self

    def _corrupt_message(self, err: BaseException) -> str:
        text = str(err)
        if "not indexed" in text:
            return (
                f"{self.path}: truncated ROS1 bag (it has no index); "
                "`rosbag reindex` from ROS can repair it"
            )
        hint = "; `rosbag reindex` from ROS may repair it" if self.storage == "ros1" else ""
        return f"{self.path}: truncated or corrupted bag ({_describe(err)}){hint}"

    def _open_rosbags(self) -> None:
        reader = Ros1Reader(self.path) if self.storage == "ros1" else Ros2Reader(self.path)
        reader.open()
        self._reader = reader
        for conn in reader.connections:
            msgdef = conn.msgdef.data if conn.msgdef else ""
            kind = "idl" if conn.msgdef and conn.msgdef.format.name == "IDL" else "msg"
            self._conns.append(_Conn(conn.topic, conn.msgtype, conn.msgcount, msgdef, kind, conn))
        if self._conns:
            self.start_ns, self.end_ns = reader.start_time, reader.end_time

    def _open_mcap_ros1(self) -> None:
        from mcap.reader import make_reader

        self._mcap_file = self.path.open("rb")
        reader = make_reader(self._mcap_file)
        summary = reader.get_summary()
        if summary is None:
            raise VagnError(f"{self.path}: truncated MCAP file (no summary section)")
        self._reader = reader
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for cid, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                continue
            msgtype = _ros2_typename(schema.name)
            text = schema.data.decode(errors="replace") if schema.encoding == "ros1msg" else ""
            self._conns.append(_Conn(channel.topic, msgtype, counts.get(cid, 0), text, "msg", cid))
        if summary.statistics:
            self.start_ns = summary.statistics.message_start_time
            self.end_ns = summary.statistics.message_end_time

    def close(self) -> None:
        if self._reader is not None and self.storage != "mcap-ros1":
            # closing a reader that failed half-way may fail again
            with contextlib.suppress(Exception):
                self._reader.close()
        if self._mcap_file is not None:
            self._mcap_file.close()
        self._reader = None
        self._mcap_file = None

    def __enter__(self) -> BagFile:
        return self.open()

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- contents ----------------------------------------------------------------------------
    def topics(self) -> dict[str, TopicInfo]:
        infos: dict[str, TopicInfo] = {}
        for conn in self._conns:
            info = infos.setdefault(conn.topic, TopicInfo(conn.topic))
            info.msgtypes.add(conn.msgtype)
            info.count += conn.count
            info.connections += 1
        return dict(sorted(infos.items()))

    def _typestore(self, conns: list[_Conn]) -> Typestore:
        store = get_typestore(Stores.EMPTY)
        types: dict[str, Any] = {}
        if any(not c.msgdef for c in conns):
            if self.ros_version == 1:
                fallback = get_typestore(Stores.ROS1_NOETIC)
                types.update(fallback.fielddefs)
                for name, text in ROS1_EXTRA_TYPES.items():
                    types.update(get_types_from_msg(text, name))
            else:
                types.update(get_typestore(Stores.ROS2_HUMBLE).fielddefs)
        for conn in conns:
            if not conn.msgdef:
                continue
            try:
                if conn.msgdef_kind == "idl":
                    parts = conn.msgdef.split(IDL_SEPARATOR)
                    if conn.msgdef.startswith(IDL_SEPARATOR + "IDL: "):
                        for part in parts[1:]:
                            types.update(get_types_from_idl(part.split("\n", 1)[1]))
                    else:
                        types.update(get_types_from_idl(conn.msgdef))
                else:
                    types.update(get_types_from_msg(conn.msgdef, conn.msgtype))
            except Exception as err:
                raise VagnError(
                    f"{self.path}: topic {conn.topic}: cannot parse the definition of "
                    f"{conn.msgtype} stored in the bag ({_describe(err)})"
                ) from None
        try:
            store.register(types)
        except Exception as err:
            raise VagnError(
                f"{self.path}: conflicting message definitions ({_describe(err)})"
            ) from None
        return store

    def messages(
        self, wanted: Mapping[str, Collection[str]]
    ) -> Iterator[tuple[str, str, int, Any]]:
        """Yield (topic, msgtype, record_time_ns, message) for `wanted` topic → accepted types,
        in record-time order."""
        conns = [c for c in self._conns if c.topic in wanted and c.msgtype in wanted[c.topic]]
        if not conns:
            return
        store = self._typestore(conns)
        for c in conns:
            if c.msgtype not in store.types:
                raise VagnError(
                    f"{self.path}: topic {c.topic}: message type {c.msgtype} is not defined in "
                    "the bag nor known to the ROS type store"
                )
        deserialize = store.deserialize_ros1 if self.ros_version == 1 else store.deserialize_cdr
        if self.storage == "mcap-ros1":
            by_id = {c.handle: c for c in conns}
            raw_iter = self._mcap_raw(list(by_id))
            lookup = by_id
        else:
            by_conn = {id(c.handle): c for c in conns}
            raw_iter = (
                (id(conn), t, raw)
                for conn, t, raw in self._reader.messages(connections=[c.handle for c in conns])
            )
            lookup = by_conn
        while True:
            try:
                item = next(raw_iter, None)
                if item is None:
                    return
                key, record_ns, raw = item
                conn = lookup[key]
                msg = deserialize(raw, conn.msgtype)
            except VagnError:
                raise
            except Exception as err:
                raise VagnError(self._corrupt_message(err)) from None
            yield conn.topic, conn.msgtype, record_ns, msg

    def _mcap_raw(self, channel_ids: list[int]) -> Iterator[tuple[int, int, bytes]]:
        topics = [c.topic for c in self._conns if c.handle in channel_ids]
        for _schema, channel, message in self._reader.iter_messages(
            topics=topics, log_time_order=True
        ):
            if channel.id in channel_ids:
                yield channel.id, message.log_time, message.data


def _ros2_typename(name: str) -> str:
    """'sensor_msgs/LaserScan' → 'sensor_msgs/msg/LaserScan' (ROS1 schema names)."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else name


def summarize_topics(paths: list[Path]) -> dict[str, TopicInfo]:
    """Topics over several bags (used for auto-detection)."""
    merged: dict[str, TopicInfo] = defaultdict(lambda: TopicInfo(""))
    for path in paths:
        with BagFile(path) as bag:
            for name, info in bag.topics().items():
                m = merged[name]
                m.topic = name
                m.msgtypes |= info.msgtypes
                m.count += info.count
                m.connections += info.connections
    return dict(sorted(merged.items()))
