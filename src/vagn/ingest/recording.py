"""Which simulation made a bag: the record `vagn simulate` writes and `vagn ingest` carries on.

`vagn simulate` writes one latched `std_msgs/String` on `SIMULATION_TOPIC` at the start of the
bag, holding this record as JSON; it is plain ROS data, so it survives every storage kind and
ROS's own tools read it. No ingest role takes a `String`, so topic auto-detection never
mistakes it for anything else. `vagn ingest` copies it into the demo's manifest as
`recorded_by` (null for a real robot's bag), and `Demo.recorded_by` reads it back, so a later
stage can tell whether a course it is given is the one the demonstration was driven on.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from vagn.errors import VagnError

SIMULATION_TOPIC = "/vagn/simulation"
STRING_TYPE = "std_msgs/msg/String"
RECORD_FORMAT_VERSION = 1


@dataclass(frozen=True)
class RecordedBy:
    """The simulation that made a demonstration's bag."""

    simulator: str  #: "vagn"
    vagn_version: str
    course: str  #: the course's name
    course_file: str | None  #: its file's name, None for a course built in code
    course_sha256: str  #: `vagn.sim.course.course_sha256`: the course's canonical content
    seed: int  #: `vagn simulate --seed`
    sim_config_sha256: str | None  #: the config's robot and sim sections (canonical JSON)

    def to_json(self) -> str:
        return json.dumps(
            {"format_version": RECORD_FORMAT_VERSION, **asdict(self)}, sort_keys=True
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: str) -> RecordedBy:
        """The record in `data` (its format_version, if any, must be one this vagn reads)."""
        if not isinstance(data, dict):
            raise VagnError(f"{where}: the simulation record must be a mapping")
        version = data.get("format_version", RECORD_FORMAT_VERSION)
        if version != RECORD_FORMAT_VERSION:
            raise VagnError(f"{where}: simulation record format_version {version!r} is unknown")
        strings = ("simulator", "vagn_version", "course", "course_sha256")
        optional = ("course_file", "sim_config_sha256")
        for key in strings:
            if not isinstance(data.get(key), str) or not data[key]:
                raise VagnError(f"{where}: the simulation record's '{key}' must be a string")
        for key in optional:
            if data.get(key) is not None and not isinstance(data[key], str):
                raise VagnError(f"{where}: the simulation record's '{key}' must be a string")
        seed = data.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise VagnError(f"{where}: the simulation record's 'seed' must be an integer")
        return cls(
            simulator=data["simulator"],
            vagn_version=data["vagn_version"],
            course=data["course"],
            course_file=data.get("course_file"),
            course_sha256=data["course_sha256"],
            seed=seed,
            sim_config_sha256=data.get("sim_config_sha256"),
        )

    @classmethod
    def from_json(cls, text: str, where: str) -> RecordedBy:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise VagnError(f"{where}: the simulation record is not valid JSON ({err})") from None
        return cls.from_dict(data, where)
