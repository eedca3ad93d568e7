"""Atomic writes: an artifact appears complete or not at all.

Every stage writes into a temporary sibling and renames it into place; an existing artifact is
replaced only after the new one is complete, so a crash or a bad input never leaves a half-
written file that a later stage would trust.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path


def temporary_sibling(out: Path, directory: bool = False) -> Path:
    """A fresh, hidden path next to `out` (same filesystem, so the final rename is atomic)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    if directory:
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    fd, name = tempfile.mkstemp(prefix=f".{out.name}.tmp-", dir=out.parent)
    os.close(fd)
    os.unlink(name)
    return Path(name)


def replace_path(new: Path, out: Path) -> None:
    """Move `new` (a file or a directory) to `out`, replacing whatever `out` was."""
    if not out.exists() and not out.is_symlink():
        os.rename(new, out)
        return
    if out.is_file() and new.is_file():
        os.replace(new, out)
        return
    old = temporary_sibling(out)
    os.rename(out, old)
    try:
        os.rename(new, out)
    except BaseException:
        os.rename(old, out)
        raise
    if old.is_dir():
        shutil.rmtree(old, ignore_errors=True)
    else:
        old.unlink(missing_ok=True)


def remove_path(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def write_with(out: Path, write: Callable[[Path], object]) -> Path:
    """Have `write` fill a temporary sibling of `out`, then rename it into place."""
    tmp = temporary_sibling(out)
    try:
        write(tmp)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def write_text(out: Path, text: str) -> None:
    """Write a small text file atomically."""
    write_with(out, lambda tmp: tmp.write_text(text))
