"""Ingest: ROS bags → the synchronized demo dataset (`Demo`)."""

from vagn.ingest.core import IngestResult, ingest
from vagn.ingest.dataset import Demo

__all__ = ["Demo", "IngestResult", "ingest"]
