"""Writing real ROS bags (ROS1 `.bag`, ROS2 sqlite3 / mcap directories, standalone `.mcap`).

The simulator and the tests write through `BagWriter`, which takes
messages built with `vagn.sim.messages` for the typestore of the bag's ROS version and serializes
them with rosbags (ROS1 / CDR) into rosbags' or mcap's writers.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import yaml
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from vagn.ingest.bags import ROS1_EXTRA_TYPES

_NO_TIME = QosTime(0, 0)
#: a latched publisher in ROS2: keep the last message, reliable, transient local
_LATCHED_QOS = Qos(
    QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
    _NO_TIME, _NO_TIME, QosLiveliness.AUTOMATIC, _NO_TIME, False,
)
_LATCHED_QOS_YAML = {
    "history": "keep_last",
    "depth": 1,
    "reliability": "reliable",
    "durability": "transient_local",
    "deadline": {"sec": 0, "nsec": 0},
    "lifespan": {"sec": 0, "nsec": 0},
    "liveliness": "automatic",
    "liveliness_lease_duration": {"sec": 0, "nsec": 0},
    "avoid_ros_namespace_conventions": False,
}

Storage = Literal["ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1", "mcap-ros2"]
STORAGES: tuple[Storage, ...] = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1", "mcap-ros2")


def ros1_typestore() -> Typestore:
    """ROS1 Noetic's message types, with tf2_msgs/TFMessage and tf/tfMessage added."""
    store = get_typestore(Stores.ROS1_NOETIC)
    types: dict[str, Any] = {}
    for name, text in ROS1_EXTRA_TYPES.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def ros2_typestore() -> Typestore:
    return get_typestore(Stores.ROS2_HUMBLE)


def typestore_for(storage: Storage) -> Typestore:
    return ros1_typestore() if storage in ("ros1", "mcap-ros1") else ros2_typestore()


class BagWriter:
    """Write messages to a new bag of the given storage kind.

    `store_definitions=False` writes a ROS2 sqlite3 bag without message definitions, as
    Humble-era rosbag2 did.
    """

    def __init__(
        self,
        path: str | Path,
        storage: Storage,
        *,
        typestore: Typestore | None = None,
        store_definitions: bool = True,
    ) -> None:
        if storage not in STORAGES:
            raise ValueError(f"unknown storage {storage!r}; choose one of {STORAGES}")
        self.path = Path(path)
        self.storage = storage
        self.typestore = typestore or typestore_for(storage)
        self.store_definitions = store_definitions
        self._topics: dict[tuple[str, str], Any] = {}
        self._ros1 = storage in ("ros1", "mcap-ros1")
        self._writer: Any
        self._mcap_stream: Any = None
        if storage == "ros1":
            self._writer = Ros1Writer(self.path)
            self._writer.open()
        elif storage in ("ros2-sqlite3", "ros2-mcap"):
            plugin = StoragePlugin.SQLITE3 if storage == "ros2-sqlite3" else StoragePlugin.MCAP
            self._writer = Ros2Writer(self.path, version=9, storage_plugin=plugin)
            self._writer.open()
        else:
            self._mcap_stream = self.path.open("wb")
            self._writer = McapWriter(self._mcap_stream)
            self._writer.start(profile="ros1" if self._ros1 else "ros2", library="vagn")
            self._schemas: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str, *, latched: bool = False) -> Any:
        """Register a connection (topic, type); a topic may get several connections.

        `latched`: published latched, as ROS1's `latching=1` connection header and ROS2's
        transient-local durability record it (`rosbag play` then republishes it so)."""
        key = (topic, msgtype)
        if key in self._topics:
            return self._topics[key]
        if self.storage == "ros1":
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore, latching=1 if latched else None
            )
        elif self.storage in ("ros2-sqlite3", "ros2-mcap"):
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=[_LATCHED_QOS] if latched else (),
            )
        else:
            if msgtype not in self._schemas:
                text, _ = self.typestore.generate_msgdef(
                    msgtype, ros_version=1 if self._ros1 else 2
                )
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype.replace("/msg/", "/") if self._ros1 else msgtype,
                    encoding="ros1msg" if self._ros1 else "ros2msg",
                    data=text.encode(),
                )
            metadata = {}
            if latched:  # what ROS1's mcap conversion and rosbag2's mcap storage write
                metadata = (
                    {"latching": "1"}
                    if self._ros1
                    else {"offered_qos_profiles": yaml.safe_dump([_LATCHED_QOS_YAML])}
                )
            conn = self._writer.register_channel(
                topic=topic,
                message_encoding="ros1" if self._ros1 else "cdr",
                schema_id=self._schemas[msgtype],
                metadata=metadata,
            )
        self._topics[key] = conn
        return conn

    def write(self, topic: str, stamp_ns: int, message: Any, *, latched: bool = False) -> None:
        """Write one message with record time `stamp_ns` (the connection is added on first use,
        latched if `latched`)."""
        msgtype = message.__msgtype__
        conn = self.add_topic(topic, msgtype, latched=latched)
        if self._ros1:
            data = self.typestore.serialize_ros1(message, msgtype)
        else:
            data = self.typestore.serialize_cdr(message, msgtype)
        if self._mcap_stream is not None:
            self._writer.add_message(
                channel_id=conn, log_time=stamp_ns, data=bytes(data), publish_time=stamp_ns
            )
        else:
            self._writer.write(conn, stamp_ns, data)

    def close(self) -> None:
        if self._mcap_stream is not None:
            self._writer.finish()
            self._mcap_stream.close()
        else:
            self._writer.close()
        if self.storage == "ros2-sqlite3" and not self.store_definitions:
            for db in self.path.glob("*.db3"):
                with sqlite3.connect(db) as con:
                    con.execute("DELETE FROM message_definitions")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
