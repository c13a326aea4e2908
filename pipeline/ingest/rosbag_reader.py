"""ROS bags: ROS 2 bag folders (``metadata.yaml`` + ``.db3`` or ``.mcap``), bare ``.db3`` files, ROS 1 ``.bag``.

Read with ``rosbags`` (pure Python, the readers and type system the ROS
tooling ecosystem without a ROS installation relies on): its readers give the
connections (topic, type, the file's own message definition) and the raw
payloads; the payloads are decoded in bulk by
:class:`~pipeline.ingest.ros_decoder.RosTopicDecoder`, the same decoder the
MCAP reader uses for ``cdr`` channels.

- A bag folder whose storage is MCAP is read file by file by
  :func:`pipeline.ingest.mcap_reader.read_mcap` (so a damaged MCAP gets its
  salvage); ``.db3`` and ``.bag`` through the ``rosbags`` readers.
- ``metadata.yaml``'s ``custom_data`` becomes metadata
  (``custom_data.<key>``); the key ``pipeline.metadata`` (JSON, what
  :mod:`pipeline.logformat.ros2` writes) is the log's own metadata.
- Damage: a bag ``rosbags`` cannot open (not a bag, an unindexed or cut
  ROS 1 bag, a malformed ``metadata.yaml``, a database that is not SQLite) is
  a :class:`RosbagError` naming the file and what ``rosbags`` says.  An error
  while the messages are read keeps what was read before it
  (``completeness = "truncated"``, warned).  A ``.db3`` has no message order
  guarantee beyond its timestamp index; messages are read in time order.
- Message types without a definition in the file fall back to the standard
  types (older rosbag2 ``.db3`` files store none); a custom type without a
  definition skips its topic with a warning, or fails if the rig config maps
  it (:class:`~pipeline.ingest.errors.DecodeError`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest.errors import DecodeError, IngestError, NoMessagesError
from pipeline.ingest.mcap_decode import Batch, SourceOut
from pipeline.ingest.mcap_mapping import McapMapping, as_mapping
from pipeline.ingest.raw import RawChannel, RawLog, SourceInfo, worst_completeness
from pipeline.ingest.ros_decoder import RosTopicDecoder
from pipeline.ingest.ros_types import normalize_type, typestore_from_definitions

__all__ = ["RosbagError", "bag_metadata", "is_rosbag2_folder", "read_rosbag"]

ROS1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"


class RosbagError(IngestError):
    """A ROS bag cannot be opened or read."""


def is_rosbag2_folder(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def bag_metadata(folder: Path) -> tuple[dict[str, Any], list[str]]:
    """Metadata from a bag folder's ``metadata.yaml`` custom_data (and the warnings)."""
    target = folder / "metadata.yaml"
    if not target.is_file():
        return {}, []
    try:
        import yaml  # PyYAML's C loader: ruamel (rosbags' own) takes ~0.2 s per metadata.yaml

        doc = yaml.load(target.read_text(encoding="utf-8"), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        info = (doc or {}).get("rosbag2_bagfile_information", {}) or {}
        custom = info.get("custom_data") or {}
    except Exception as exc:  # YAML errors, a non-mapping document
        return {}, [f"{target}: metadata.yaml unreadable ({type(exc).__name__}); its custom_data ignored"]
    metadata: dict[str, Any] = {}
    warnings: list[str] = []
    for key, value in dict(custom).items():
        if key == "pipeline.warnings":
            try:
                warnings.extend(str(w) for w in json.loads(str(value)))
                continue
            except (ValueError, TypeError):
                pass
        if key == "pipeline.completeness" and str(value) in ("complete", "truncated", "corrupt"):
            metadata["__completeness__"] = str(value)
            continue
        if key == "pipeline.metadata":
            try:
                decoded = json.loads(str(value))
                if isinstance(decoded, dict):
                    metadata.update(decoded)
                    continue
            except ValueError:
                pass
            warnings.append("custom_data 'pipeline.metadata' is not a JSON object; kept as a string")
        metadata[f"custom_data.{key}"] = str(value)
    if info.get("ros_distro"):
        metadata.setdefault("ros_distro", str(info["ros_distro"]))
    return metadata, warnings


def read_rosbag(path: str | os.PathLike[str], mapping: McapMapping | None = None) -> RawLog:
    """Read a ROS 2 bag folder, a ``.db3`` file or a ROS 1 ``.bag`` into a RawLog."""
    target = Path(path)
    spec = as_mapping(mapping)
    if target.is_dir():
        mcaps = sorted(target.glob("*.mcap"))
        if mcaps and not list(target.glob("*.db3")):
            return _read_mcap_folder(target, mcaps, spec)
    with open(target if target.is_file() else target / "metadata.yaml", "rb") as stream:
        head = stream.read(len(SQLITE_MAGIC))
    ros1 = target.is_file() and (head.startswith(ROS1_MAGIC[:9]) or target.suffix.lower() == ".bag")
    raw = _read_with_rosbags(target, spec, ros1)
    folder = target if target.is_dir() else target.parent
    extra, warnings = bag_metadata(folder) if not ros1 else ({}, [])
    raw.completeness = worst_completeness(raw.completeness, extra.pop("__completeness__", "complete"))
    raw.metadata = {**extra, **raw.metadata}
    raw.warnings = warnings + raw.warnings
    return _apply_origin(raw)


def folder_sha256(folder: Path) -> str:
    """SHA-256 over a bag folder's files (name and bytes, sorted by name)."""
    import hashlib

    digest = hashlib.sha256()
    for item in sorted(p for p in folder.iterdir() if p.is_file()):
        digest.update(item.name.encode() + b"\x00")
        with open(item, "rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def with_bag_metadata(raw: RawLog, folder: Path) -> RawLog:
    """``metadata.yaml``'s custom_data merged into a RawLog read from a file of ``folder``."""
    extra, warnings = bag_metadata(folder)
    written = extra.pop("__completeness__", "complete")
    raw.completeness = worst_completeness(raw.completeness, written)
    # rosbags' MCAP storage repeats metadata.yaml in a "rosbag2" record: keep one copy
    kept = {k: v for k, v in raw.metadata.items() if not k.startswith("rosbag2.")}
    raw.metadata = {**kept, **extra}
    raw.warnings = warnings + raw.warnings
    if raw.format == "mcap" and any(i.encoding in ("cdr", "ros1") for i in raw.sources.values()):
        raw.format = "ros2-mcap"
    return _apply_origin(raw)


def _read_mcap_folder(folder: Path, files: list[Path], spec: McapMapping) -> RawLog:
    from pipeline.ingest.mcap_reader import read_mcap

    parts = [read_mcap(f, spec) for f in files]
    raw = parts[0] if len(parts) == 1 else _merge(folder, parts)
    raw.path = folder
    return with_bag_metadata(raw, folder)


def _apply_origin(raw: RawLog) -> RawLog:
    """t = 0 at the metadata's ``start_time_ns`` when it gives one (the exporter's logs)."""
    start = raw.metadata.get("start_time_ns")
    if isinstance(start, int) and not isinstance(start, bool) and start >= 0 and start != raw.time_origin_ns:
        shift = (raw.time_origin_ns - start) / 1e9
        done: dict[int, np.ndarray] = {}
        for name, ch in list(raw.channels.items()):
            t = done.get(id(ch.time))
            if t is None:
                t = done[id(ch.time)] = ch.time + shift
            raw.channels[name] = RawChannel(t, ch.values, ch.unit)
        raw.time_origin_ns = start
    return raw


def _merge(folder: Path, parts: list[RawLog]) -> RawLog:
    """Split bag files (``name_0.mcap``, ``name_1.mcap``): channels concatenated on one origin."""
    origin = min(p.time_origin_ns for p in parts)
    channels: dict[str, RawChannel] = {}
    pieces: dict[str, list[tuple[np.ndarray, np.ndarray, str | None]]] = {}
    sources: dict[str, SourceInfo] = {}
    for p in parts:
        shift = (p.time_origin_ns - origin) / 1e9
        for name, ch in p.channels.items():
            pieces.setdefault(name, []).append((ch.time + shift, ch.values, ch.unit))
        sources.update(p.sources)
    for name, items in pieces.items():
        t = np.concatenate([i[0] for i in items])
        v = np.concatenate([i[1] for i in items])
        order = np.argsort(t, kind="stable")
        channels[name] = RawChannel(t[order], v[order], items[0][2])
    return RawLog(path=folder, channels=channels, metadata=dict(parts[0].metadata),
                  completeness=worst_completeness(*[p.completeness for p in parts]),
                  warnings=[w for p in parts for w in p.warnings], time_origin_ns=origin, sources=sources,
                  format="ros2-mcap")


def _open(target: Path, ros1: bool):
    try:
        if ros1:
            from rosbags.rosbag1 import Reader as Ros1Reader

            reader = Ros1Reader(target)
        else:
            from rosbags.rosbag2 import Reader as Ros2Reader

            reader = Ros2Reader(target)
        reader.open()
    except Exception as exc:  # rosbags' ReaderError, sqlite/apsw errors, YAML errors, OSError
        kind = "ROS 1 bag" if ros1 else "ROS 2 bag"
        raise RosbagError(target, f"cannot be opened as a {kind}: {_why(exc)}") from exc
    return reader


def _why(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:300]


def _read_with_rosbags(target: Path, spec: McapMapping, ros1: bool) -> RawLog:
    reader = _open(target, ros1)
    warnings: list[str] = []
    truncated = False
    try:
        connections = list(reader.connections)
        definitions = [(c.msgtype, _fmt(c, ros1), c.msgdef.data if c.msgdef else "") for c in connections]
        store, problems = typestore_from_definitions(target, definitions, ros1=ros1)
        decoders: dict[int, Any] = {}
        for c in connections:
            topic_spec = spec.spec(c.topic)
            if spec.only_listed and topic_spec is None:
                continue
            msgtype = normalize_type(c.msgtype)
            if msgtype in problems:
                if topic_spec is not None:
                    raise DecodeError(target, f"topic {c.topic!r} ({c.msgtype}): {problems[msgtype]}")
                warnings.append(f"topic {c.topic!r} ({c.msgtype}): {problems[msgtype]}; its messages are skipped")
                continue
            decoders[c.id] = RosTopicDecoder(c.topic, msgtype, store, ros1=ros1, spec=topic_spec)
        payloads: dict[int, list[bytes]] = {cid: [] for cid in decoders}
        stamps: dict[int, list[int]] = {cid: [] for cid in decoders}
        wanted = [c for c in connections if c.id in decoders]
        n_read = 0
        not_bytes = 0
        try:
            for conn, stamp, data in reader.messages(connections=wanted):
                if not isinstance(data, (bytes, bytearray, memoryview)) or not isinstance(stamp, int):
                    not_bytes += 1  # a damaged .db3 row (SQLite keeps any type in any column)
                    continue
                payloads[conn.id].append(bytes(data))
                stamps[conn.id].append(stamp)
                n_read += 1
        except Exception as exc:  # a damaged bag: keep what was read
            truncated = True
            warnings.append(f"reading stopped after {n_read} messages: {_why(exc)}; the rest of the bag is lost")
        if not_bytes:
            warnings.append(f"{not_bytes} message rows whose data or timestamp is not bytes / an integer skipped")
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - closing a damaged bag may fail again; the data is read
            pass
    raw = _assemble(target, decoders, payloads, stamps, warnings, truncated, ros1)
    if not_bytes:
        raw.completeness = "corrupt"  # samples missing inside the kept range
    return raw


def _fmt(conn: Any, ros1: bool) -> str:
    if conn.msgdef is None or not conn.msgdef.data:
        return ""
    name = getattr(conn.msgdef.format, "name", str(conn.msgdef.format)).lower()
    if ros1:
        return "ros1msg"
    return "ros2idl" if name == "idl" else ("ros2msg" if name == "msg" else "")


def _assemble(target: Path, decoders: dict[int, RosTopicDecoder], payloads, stamps, warnings: list[str],
              truncated: bool, ros1: bool) -> RawLog:
    outs: list[SourceOut] = []
    errors: list[str] = []
    total = 0
    corrupt = False
    for cid, dec in decoders.items():
        datas = payloads.pop(cid)
        if datas:
            lens = np.fromiter((len(d) for d in datas), np.int64, len(datas))
            offs = np.zeros(lens.size, np.int64)
            np.cumsum(lens[:-1], out=offs[1:])
            buf = np.frombuffer(b"".join(datas), np.uint8)
            del datas
            dec.feed(Batch(buf, np.asarray(stamps.pop(cid), np.int64), offs, lens))
            total += int(lens.size)
        try:
            outs.extend(dec.finish(0))
        except DecodeError as exc:
            errors.append(str(exc))
            continue
        warnings.extend(dec.warnings)
        corrupt = corrupt or bool(dec.counts.bad)
    if total == 0:
        raise NoMessagesError(target, "the bag holds no messages" + (f" ({warnings[-1]})" if warnings else ""))
    if errors:
        raise DecodeError(target, errors[0] + (f" (and {len(errors) - 1} more topics)" if len(errors) > 1 else ""))
    firsts = [int(o.time_ns[0]) for o in outs if o.time_ns.size]
    origin = min(firsts) if firsts else 0
    channels: dict[str, RawChannel] = {}
    sources: dict[str, SourceInfo] = {}
    seconds: dict[int, np.ndarray] = {}
    for out in outs:
        t = seconds.get(id(out.time_ns))
        if t is None:
            t = seconds[id(out.time_ns)] = (out.time_ns - origin) / 1e9
        channels[out.name] = RawChannel(t, out.values, out.unit)
        sources[out.name] = out.info
    completeness = "corrupt" if corrupt else ("truncated" if truncated else "complete")
    return RawLog(path=target, channels=channels, metadata={}, completeness=completeness, warnings=warnings,
                  time_origin_ns=origin, sources=sources, format="ros1-bag" if ros1 else "ros2-db3")
