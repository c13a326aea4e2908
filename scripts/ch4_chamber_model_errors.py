"""Ch. IV energy observer: the dissertation's chamber (eq. 22 with eq. 44's loss) against ours, per shipped run.

    python scripts/ch4_chamber_model_errors.py [--from-truth] [--after SECONDS]

Max |estimate - reference| [atm] per chamber for t >= ``--after`` (default 8 s), both observers fed the
identified valve model (``valve_source="identified"``; ours with ``observer_chamber="ours"``, the packaged
models); reference the emulator's truth and, on sensors runs, the measured (30 Hz filtered) pressure.
``--from-truth`` starts both observers at the truth's first pressures instead of the book's 101 kPa (a
diagnosis: it reads truth channels).  docs/IDENTIFICATION.md, "Ours beside the dissertation's ... Ch. IV".
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pipeline.condition import condition
from pipeline.ingest import read_log
from pipeline.observe.offline import run_observers
from pipeline.physics.params import load_rig

ATM = 101325.0
RUNS = ["chemo_sine_0p5hz_sensors", "chemo_sine_0p5hz_observer", "chemo_sine_1hz_sensors", "chemo_sine_1hz_observer",
        "chemo_sine_2hz_sensors", "chemo_sine_2hz_observer", "chemo_square_0p5hz_sensors", "chemo_square_0p5hz_observer"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from-truth", action="store_true")
    parser.add_argument("--after", type=float, default=8.0)
    parser.add_argument("--datasets", default=str(Path(__file__).resolve().parents[1] / "datasets"))
    args = parser.parse_args()
    rig = load_rig("ch4_centralized")
    print(f"max |estimate - reference| [atm], a/b, t >= {args.after} s; reference truth | measured")
    for name in RUNS:
        log = condition(read_log(Path(args.datasets) / f"{name}.mcap"))
        start = ((float(log.channel("truth/pressure_a")[0]), float(log.channel("truth/pressure_b")[0]))
                 if args.from_truth else 101325.0)
        row = [f"{name:28s}"]
        for label, extra in (("dissertation's", {}), ("ours", {"observer_chamber": "ours"})):
            pa, pb = run_observers(log, rig, observers=("energy",), valve_source="identified", initial_pressure=start,
                                   **extra).estimates["energy"]
            sel = log.time >= args.after
            parts = []
            for ref in ("truth/pressure", "pressure"):
                if log.has(f"{ref}_a"):
                    parts.append(f"{np.max(np.abs(pa - log.channel(f'{ref}_a'))[sel]) / ATM:.2f}/"
                                 f"{np.max(np.abs(pb - log.channel(f'{ref}_b'))[sel]) / ATM:.2f}")
            row.append(f"{label} {' | '.join(parts)}")
        print("  ".join(row), flush=True)


if __name__ == "__main__":
    main()
