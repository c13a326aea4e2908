"""Finding the logs of a batch: files given directly plus every ``*.mcap`` / ``*.csv`` under folders.

Rules (docs/BATCH.md):

- a file named on the command line is taken whatever its extension (the user asked for it);
  its root is its folder;
- a folder is walked recursively; files ending in ``.mcap``, ``.csv``, ``.db3``, ``.bag``, ``.mat``,
  ``.tdms`` or ``.mf4`` (any case) are taken,
  everything else (notes.txt, parameter files ...) is ignored; the folder is the root;
- hidden folders and files (name starting with ``.``: ``.tmp``, ``.git``) are skipped;
- symbolic links to folders are followed, but a folder already visited (same device and
  inode) is not entered again, so link loops end;
- the batch output folder is skipped wherever it sits inside an input folder;
- the same file reached twice (two inputs, a link) is listed once, under the first root.

Each log gets a ``key``: its path relative to its root with separators and dots replaced by
``_`` (``sub/a.mcap`` -> ``sub_a_mcap``), made unique by a ``_2``, ``_3`` ... suffix in
discovery order; ``OUT/runs/<key>/`` holds its outputs.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

from pipeline.errors import BadInputError

#: Extensions taken from folders (compared lower-case); the lab formats of docs/FORMATS.md too
#: (a ROS 2 bag folder is walked like any folder: its .mcap / .db3 file is the log).
LOG_SUFFIXES = (".mcap", ".csv", ".db3", ".bag", ".mat", ".tdms", ".mf4")


def _walk(root: Path, skip: set[tuple[int, int]]) -> list[Path]:
    """Log files under ``root`` (recursive, links followed once, hidden names skipped)."""
    found: list[Path] = []
    seen: set[tuple[int, int]] = set()

    def visit(folder: Path) -> None:
        try:
            st = folder.stat()
        except OSError:
            return
        ident = (st.st_dev, st.st_ino)
        if ident in seen or ident in skip:
            return
        seen.add(ident)
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            return
        for entry in entries:
            if entry.name.startswith("."):
                continue
            path = Path(entry.path)
            try:
                if entry.is_dir(follow_symlinks=True):
                    visit(path)
                elif entry.is_file(follow_symlinks=True) and path.suffix.lower() in LOG_SUFFIXES:
                    found.append(path)
            except OSError:
                continue

    visit(root)
    return found


def discover(inputs: Sequence[str | os.PathLike], outdir: str | os.PathLike | None = None) -> list[tuple[Path, Path]]:
    """``(root, path)`` of every log of the batch, sorted by (root, path); absolute paths.

    Raises:
        BadInputError: an input does not exist.
    """
    skip: set[tuple[int, int]] = set()
    if outdir is not None and Path(outdir).is_dir():
        st = Path(outdir).stat()
        skip.add((st.st_dev, st.st_ino))
    pairs: list[tuple[Path, Path]] = []
    for item in inputs:
        p = Path(item).absolute()
        if p.is_dir():
            pairs.extend((p, f) for f in _walk(p, skip))
        elif p.is_file():
            pairs.append((p.parent, p))
        else:
            raise BadInputError(f"batch input {item}: no such file or folder")
    pairs.sort(key=lambda rp: (str(rp[0]), str(rp[1])))
    unique: list[tuple[Path, Path]] = []
    seen: set[tuple[int, int]] = set()
    for root, path in pairs:
        st = path.stat()
        ident = (st.st_dev, st.st_ino)
        if ident in seen:
            continue
        seen.add(ident)
        unique.append((root, path))
    return unique


def log_keys(pairs: Sequence[tuple[Path, Path]]) -> list[str]:
    """The unique output key of each ``(root, path)`` (module docstring), in the same order."""
    keys: list[str] = []
    used: set[str] = set()
    for root, path in pairs:
        rel = path.relative_to(root).as_posix()
        base = re.sub(r"[/\\.]", "_", rel)
        key, n = base, 1
        while key in used:
            n += 1
            key = f"{base}_{n}"
        used.add(key)
        keys.append(key)
    return keys


__all__ = ["LOG_SUFFIXES", "discover", "log_keys"]
