"""`vagn info`: what is in a bag, or a summary of a demo directory."""

from __future__ import annotations

from pathlib import Path

from vagn.errors import VagnError
from vagn.ingest.bags import BagFile
from vagn.ingest.dataset import MANIFEST, Demo


def describe(path: Path) -> str:
    """A human-readable description of a bag (storage, duration, topics) or a demo."""
    if not path.exists():
        raise VagnError(f"not found: {path}")
    if path.is_dir() and (path / MANIFEST).is_file():
        return Demo.load(path).summary()
    with BagFile(path) as bag:
        topics = bag.topics()
        duration = max(0, bag.end_ns - bag.start_ns) / 1e9
        lines = [
            f"bag {path}",
            f"  storage: {bag.storage}",
            f"  duration: {duration:.2f} s ({bag.start_ns / 1e9:.3f} – {bag.end_ns / 1e9:.3f})",
            f"  messages: {sum(t.count for t in topics.values())}",
            "  topics:",
        ]
        width = max((len(t) for t in topics), default=0)
        for name, info in topics.items():
            rate = f"{info.count / duration:7.2f} Hz" if duration > 0 else ""
            conns = f" ({info.connections} connections)" if info.connections > 1 else ""
            lines.append(
                f"    {name:<{width}}  {', '.join(sorted(info.msgtypes))}  "
                f"{info.count} msgs {rate}{conns}"
            )
    return "\n".join(lines)
