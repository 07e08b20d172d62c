"""A dataset folder as a rosbag2 bag: its ``metadata.yaml`` (storage ``mcap``).

ROS 2 tools (``ros2 bag info``, ``ros2 bag play``) and ``rosbags``' ``AnyReader`` open a folder
whose ``metadata.yaml`` lists its storage files; the files of one bag are read one after the
other in the listed order, so they are listed by starting time and must not overlap in time
(:class:`~pepperjax.io.DatasetWriter` stamps each measurement after the previous one).
The file is written in rosbag2's metadata version 5 (ROS 2 Humble and later read it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader

from .._errors import DataError

__all__ = ["BAG_METADATA", "bag_metadata", "file_summary", "write_bag_metadata"]

BAG_METADATA = "metadata.yaml"
"""File name of the rosbag2 metadata in a dataset folder."""

_VERSION = 5
# libyaml's emitter when present: the same text as yaml.safe_dump (tests/test_bag.py checks it),
# ~5x faster, and the file is rebuilt after every measurement of a dataset
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def file_summary(path: str | os.PathLike) -> dict[str, Any]:
    """Time span and topics of a complete MCAP file, from its summary section.

    Returns
    -------
    dict
        ``start_ns``, ``end_ns`` (log times of the first and last message), ``message_count``
        and ``topics``: ``{topic: [ros type, message count]}``.

    Raises
    ------
    DataError
        The file has no readable summary (not an MCAP file, or cut short).
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as e:
        raise DataError(f"{p}: no readable MCAP summary ({type(e).__name__}: {e})") from e
    if summary is None or summary.statistics is None:
        raise DataError(f"{p}: no MCAP summary (file not closed, or cut short)")
    st = summary.statistics
    topics: dict[str, list] = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        n = int(st.channel_message_counts.get(cid, 0))
        name = schema.name if schema is not None else ""
        if ch.topic in topics:
            topics[ch.topic][1] += n
        else:
            topics[ch.topic] = [name, n]
    return {
        "start_ns": int(st.message_start_time),
        "end_ns": int(st.message_end_time),
        "message_count": int(st.message_count),
        "topics": topics,
    }


def bag_metadata(files: list[tuple[str, dict[str, Any]]]) -> dict[str, Any]:
    """The ``metadata.yaml`` content of a bag of ``files``: ``(relative path, file_summary)``.

    Files are listed by starting time (then path); topic counts are summed over the files.
    """
    files = sorted(files, key=lambda f: (f[1]["start_ns"], f[0]))
    topics: dict[str, list] = {}
    for _, s in files:
        for name, (kind, n) in s["topics"].items():
            if name in topics:
                topics[name][1] += int(n)
            else:
                topics[name] = [kind, int(n)]
    start = min((s["start_ns"] for _, s in files), default=0)
    end = max((s["end_ns"] for _, s in files), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": _VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(end - start)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": int(sum(s["message_count"] for _, s in files)),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": kind,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": "",
                    },
                    "message_count": n,
                }
                for name, (kind, n) in sorted(topics.items())
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel for rel, _ in files],
            "files": [
                {
                    "path": rel,
                    "starting_time": {"nanoseconds_since_epoch": int(s["start_ns"])},
                    "duration": {"nanoseconds": int(s["end_ns"] - s["start_ns"])},
                    "message_count": int(s["message_count"]),
                }
                for rel, s in files
            ],
        }
    }


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_bag_metadata(
    root: str | os.PathLike, files: list[tuple[str, dict[str, Any]]] | None = None
) -> Path:
    """Write ``root/metadata.yaml`` (atomically: a temporary file renamed into place).

    Parameters
    ----------
    root : str or Path
        The dataset folder.
    files : list of (str, dict), optional
        ``(path relative to root, file_summary)`` of each file; default: every readable
        ``*.mcap`` in ``root`` (a file without a summary, e.g. cut short, is left out).

    Returns
    -------
    Path
        The metadata file.
    """
    root = Path(root)
    if files is None:
        files = []
        for p in sorted(root.glob("*.mcap")):
            try:
                files.append((p.name, file_summary(p)))
            except DataError:
                continue
    out = root / BAG_METADATA
    _write_atomic(out, yaml.dump(bag_metadata(files), Dumper=_DUMPER, sort_keys=False))
    return out
