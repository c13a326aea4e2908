"""Ingest: any rig log (MCAP or CSV, our layout or a lab's with a rig config) -> one canonical Log.

``read_log(path, config=None, required=()) -> Log`` is the entry point every
later stage uses.  It recognises the file by its bytes (magic) or its
extension (``.mcap``; ``.csv``, ``.txt``, ``.tsv``; the lab formats of
:data:`FORMAT_SUFFIXES`: ROS 2 bag folders and ``.db3``, ROS 1 ``.bag``,
MATLAB ``.mat``, TDMS, MDF 4; docs/FORMATS.md), reads it into raw source
channels (:mod:`~pipeline.ingest.mcap_reader`, :mod:`~pipeline.ingest.csv_reader`,
:mod:`~pipeline.ingest.rosbag_reader`, :mod:`~pipeline.ingest.mat_reader`,
:mod:`~pipeline.ingest.tdms_reader`, :mod:`~pipeline.ingest.mdf_reader`),
maps and converts them to canonical channels in SI units on one time axis
(:mod:`~pipeline.ingest.canonical`), checks them (:mod:`~pipeline.ingest.validate`)
and records the file's SHA-256.  The input file is only ever opened for reading.

Every documented failure is an :class:`~pipeline.ingest.errors.IngestError`
(a :class:`~pipeline.errors.BadInputError`, exit code 2) naming the file and,
where it applies, the channel and the time or line.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.ingest.errors import (
    ChannelUnitError,
    ConfigError,
    CsvFormatError,
    DecodeError,
    FileEmptyError,
    IngestError,
    MagicError,
    MissingChannelError,
    NoMessagesError,
    NonFiniteValueError,
    NotALogError,
    TimestampError,
    UnknownTopicError,
)

if TYPE_CHECKING:
    from pipeline.ingest.config import RigConfig
    from pipeline.log import Log

__all__ = [
    "CSV_SUFFIXES",
    "FORMAT_SUFFIXES",
    "MCAP_MAGIC",
    "ChannelUnitError",
    "ConfigError",
    "CsvFormatError",
    "DecodeError",
    "FileEmptyError",
    "IngestError",
    "MagicError",
    "MissingChannelError",
    "NoMessagesError",
    "NonFiniteValueError",
    "NotALogError",
    "TimestampError",
    "UnknownTopicError",
    "detect_format",
    "read_log",
    "read_raw",
]

#: First bytes of every MCAP file (``\x89MCAP0\r\n``, MCAP spec: magic).
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Extensions read as CSV (delimiter sniffed: comma, semicolon or tab).
CSV_SUFFIXES = (".csv", ".txt", ".tsv")
#: Extensions of the lab formats (issue 12) -> format name; magic bytes win over them.
FORMAT_SUFFIXES = {".db3": "rosbag2", ".bag": "rosbag1", ".mat": "mat", ".tdms": "tdms",
                   ".mf4": "mdf", ".mdf": "mdf"}
_MAGICS = ((b"#ROSBAG V2.0", "rosbag1"), (b"SQLite format 3\x00", "rosbag2"), (b"MATLAB 5.0", "mat"),
           (b"MATLAB 7.3", "mat"), (b"TDSm", "tdms"), (b"MDF     ", "mdf"))
# Smaller files are hashed before reading: a thread costs more than it saves.
_HASH_IN_THREAD_BYTES = 4 << 20


def detect_format(path: str | os.PathLike[str]) -> str:
    """``"mcap"`` or ``"csv"``, from the magic bytes, then the extension.

    A file starting with the MCAP magic is MCAP whatever its name; a ``.mcap``
    file without it is still handed to the MCAP reader (which reports the bad
    magic as :class:`MagicError`, or salvages what it can).

    Raises:
        NotALogError: missing file, a folder, or an unknown extension without MCAP magic.
        FileEmptyError: the file has no bytes.
    """
    target = Path(path)
    try:
        if target.is_dir():
            if (target / "metadata.yaml").is_file():
                return "rosbag2"
            raise NotALogError(target, "is a folder, not a log file (nor a ROS 2 bag: no metadata.yaml)")
        size = target.stat().st_size
        with open(target, "rb") as stream:
            head = stream.read(16)
    except FileNotFoundError as exc:
        raise NotALogError(target, "no such file") from exc
    except PermissionError as exc:
        raise NotALogError(target, "cannot be read (permission denied)") from exc
    except OSError as exc:
        raise NotALogError(target, f"cannot be read ({exc.strerror or exc})") from exc
    if size == 0:
        raise FileEmptyError(target, "file is empty (0 bytes)")
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    for magic, kind in _MAGICS:
        if head.startswith(magic):
            return kind
    suffix = target.suffix.lower()
    if suffix == ".mcap":
        return "mcap"
    if suffix in CSV_SUFFIXES:
        return "csv"
    if suffix in FORMAT_SUFFIXES:
        return FORMAT_SUFFIXES[suffix]
    raise NotALogError(
        target,
        f"not an MCAP file (no MCAP magic) and extension {suffix or '(none)'!r} is not one of "
        f".mcap, {', '.join(CSV_SUFFIXES)}, {', '.join(FORMAT_SUFFIXES)}",
    )


def read_raw(path: str | os.PathLike[str], config: "RigConfig | str | os.PathLike[str] | None" = None):
    """The raw source channels of a log file (before mapping to canonical channels)."""
    from pipeline.ingest.config import load_config

    return _read_raw(Path(path), load_config(config), detect_format(path))


def _read_raw(path: Path, rig_config: "RigConfig | None", kind: str):
    mapping = rig_config.mcap if rig_config is not None else None
    if kind == "mcap":
        from pipeline.ingest.mcap_reader import read_mcap

        raw = read_mcap(path, mapping=mapping)
        if any(info.encoding in ("cdr", "ros1") for info in raw.sources.values()):
            raw.format = "ros2-mcap" if any(i.encoding == "cdr" for i in raw.sources.values()) else "ros1-mcap"
        if not raw.native and (path.parent / "metadata.yaml").is_file():  # a file of a ROS 2 bag folder
            from pipeline.ingest.rosbag_reader import with_bag_metadata

            raw = with_bag_metadata(raw, path.parent)
        return raw
    if kind in ("rosbag2", "rosbag1"):
        from pipeline.ingest.rosbag_reader import read_rosbag

        return read_rosbag(path, mapping)
    if kind == "mat":
        from pipeline.ingest.mat_reader import read_mat

        return read_mat(path, rig_config)
    if kind == "tdms":
        from pipeline.ingest.tdms_reader import read_tdms

        return read_tdms(path, rig_config)
    if kind == "mdf":
        from pipeline.ingest.mdf_reader import read_mdf

        return read_mdf(path, rig_config)
    from pipeline.ingest.csv_reader import read_csv

    return read_csv(path, rig_config)


def read_log(
    path: str | os.PathLike[str],
    config: "RigConfig | str | os.PathLike[str] | None" = None,
    required: Iterable[str] = (),
    *,
    stage: str = "ingest",
) -> "Log":
    """Read any supported log file into the canonical :class:`~pipeline.log.Log`.

    Args:
        path: ``.mcap`` (or any file with the MCAP magic), ``.csv``, ``.txt``, ``.tsv``.
        config: rig config (TOML path, an example name such as
            ``"lab_daq_semicolon"``, or a parsed :class:`RigConfig`); None for
            our native layout.
        required: canonical channels the caller needs
            (:class:`MissingChannelError` naming ``stage`` if absent).
        stage: the caller's name in that error.

    Returns:
        The canonical log: DataFrame on float seconds (the union of the
        channels' timestamps, NaN where a channel has no sample), SI units,
        metadata with ``source_file``, ``sha256`` (of the bytes read),
        per-channel rates and gaps; ``completeness`` and ``warnings`` from
        the reader (salvaged MCAP: ``truncated``/``corrupt`` with the kept and
        lost time ranges).

    Raises:
        IngestError subclasses (see :mod:`pipeline.ingest.errors`).
    """
    from pipeline.ingest.canonical import to_canonical
    from pipeline.ingest.config import load_config
    from pipeline.ingest.validate import require
    from pipeline.logformat.atomic import file_sha256

    target = Path(path)
    rig_config = load_config(config)
    kind = detect_format(target)
    if kind == "csv":
        from pipeline.ingest.csv_reader import read_csv_with_sha256

        raw, digest = read_csv_with_sha256(target, rig_config)  # hashed on the parsing pass
        if digest is None:
            digest = file_sha256(target)
    elif target.is_dir():  # a ROS 2 bag folder: the hash of its files
        from pipeline.ingest.rosbag_reader import folder_sha256

        digest = folder_sha256(target)
        raw = _read_raw(target, rig_config, kind)
    elif target.stat().st_size < _HASH_IN_THREAD_BYTES:
        digest = file_sha256(target)
        raw = _read_raw(target, rig_config, kind)
    else:
        # Hash while the reader parses (hashlib and the bulk decoders release the GIL).
        with ThreadPoolExecutor(max_workers=1) as pool:
            digest_future = pool.submit(file_sha256, target)
            raw = _read_raw(target, rig_config, kind)
            digest = digest_future.result()
    log = to_canonical(raw, rig_config, source=target, sha256=digest, consume=True)
    del raw
    log.metadata.setdefault("source_format", kind)
    wanted = list(required)
    if wanted:
        require(log, wanted, stage=stage, path=target)
    return log
