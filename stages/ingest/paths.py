"""What a recording's path must be before anything opens it: a bag is a ``.bag`` or ``.mcap`` file or a ROS 2
bag folder, a folder source is a folder, and never a FIFO or a device (opening a FIFO blocks until someone
writes to it; ``/dev/zero`` never ends, and the engine hashes every raw input)."""

from __future__ import annotations

import stat
from pathlib import Path

from schemas.errors import InputDataError

BAG_SUFFIXES = (".bag", ".mcap")
"""a ROS 1 bag file and a bare MCAP file; a ROS 2 bag is a folder holding metadata.yaml"""

_KINDS = {stat.S_ISFIFO: "a FIFO (named pipe)", stat.S_ISCHR: "a character device", stat.S_ISBLK: "a block device",
          stat.S_ISSOCK: "a socket"}


def check_regular_file(path: Path, what: str) -> Path:
    """``path`` if it is a regular file (links followed); else :class:`InputDataError` naming what it is."""
    mode = Path(path).stat().st_mode
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS.items() if test(mode)), "a folder" if stat.S_ISDIR(mode)
                    else "not a regular file")
        raise InputDataError(f"{path}: {what} must be a regular file, but this is {kind}")
    return path


def check_bag_path(path: Path) -> Path:
    """``path`` if it can be a bag: a ``.bag`` / ``.mcap`` regular file, or a folder holding ``metadata.yaml``."""
    path = Path(path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputDataError(f"{path}: a folder given as a bag must be a ROS 2 bag holding metadata.yaml; this "
                                 f"one has none (a ROS 1 bag is a .bag file)")
        return path
    check_regular_file(path, "a bag")
    if path.suffix.lower() not in BAG_SUFFIXES:
        raise InputDataError(f"{path}: not a bag file name: a ROS 1 bag ends in .bag and a bare MCAP file in .mcap "
                             f"(this one ends in {path.suffix[:20] or 'no suffix'!r})")
    return path


def check_folder_path(path: Path) -> Path:
    """``path`` if it is a folder (the folder source's root)."""
    if not Path(path).is_dir():
        raise InputDataError(f"{path}: the folder source (ingest.source.root) must be a folder")
    return path
