"""Behaviour check for speed-ups: a run's output files before and after, byte for byte.

    PYTHONPATH=OLD_CHECKOUT python scripts/compare_outputs.py run OUT_DIR/base LOG[:chunk] ...
    python scripts/compare_outputs.py run OUT_DIR/new LOG[:chunk] ...
    python scripts/compare_outputs.py diff OUT_DIR/base OUT_DIR/new

``run`` passes each LOG through ``run_log(LOG, OUT_DIR/<name>, report=False)`` in this interpreter
(``LOG:60`` adds ``chunk_seconds=60``: the streaming run; ``<name>`` is the file's stem plus ``_chunk60``);
the checkout whose ``pipeline`` is imported is printed.  ``diff`` compares derived.mcap, derived.parquet and
envelopes.parquet byte for byte (SHA-256) and summary.json key by key, floats exactly, minus the wall-clock
keys :data:`compare_summaries.VOLATILE` (``timings``, ``samples_per_second``).  Exit 0 all identical.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_summaries import differences  # noqa: E402  (VOLATILE keys are skipped there)

#: The files compared byte for byte (those a run writes; the report is not compared: it embeds timings).
FILES = ("derived.mcap", "derived.parquet", "envelopes.parquet")


def run(outdir: Path, logs: list[str]) -> int:
    import pipeline
    from pipeline.run import run_log

    print("pipeline from", pipeline.__file__, flush=True)
    for spec in logs:
        path, _, chunk = spec.partition(":")
        kw = {"chunk_seconds": float(chunk)} if chunk else {}
        name = Path(path).stem + (f"_chunk{chunk}" if chunk else "")
        start = time.process_time()
        run_log(path, outdir / name, report=False, **kw)
        print(f"{name}: {time.process_time() - start:.1f} CPU-s", flush=True)
    return 0


def _digest(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def diff(base: Path, new: Path) -> int:
    bad = 0
    for case in sorted({p.name for p in base.iterdir() if p.is_dir()} | {p.name for p in new.iterdir() if p.is_dir()}):
        a, b = base / case, new / case
        for name in FILES:
            da, db = _digest(a / name), _digest(b / name)
            if da is None and db is None:
                continue
            bad += da != db
            print(f"{case} {name}: {'identical' if da == db else 'DIFFERENT'} ({(a / name).stat().st_size if da else '-'} bytes)")
        if not (a / "summary.json").is_file() or not (b / "summary.json").is_file():
            print(f"{case} summary.json: missing")
            bad += 1
            continue
        found = differences(json.loads((a / "summary.json").read_text()), json.loads((b / "summary.json").read_text()))
        bad += bool(found)
        print(f"{case} summary.json: {'identical (wall-clock keys ignored)' if not found else 'DIFFERENT'}")
        for line in found[:20]:
            print(f"  {line}")
    print("all identical" if not bad else f"{bad} difference(s)")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) >= 3 and args[0] == "run":
        return run(Path(args[1]), args[2:])
    if len(args) == 3 and args[0] == "diff":
        return diff(Path(args[1]), Path(args[2]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main())
