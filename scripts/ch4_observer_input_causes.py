"""What limits the Ch. IV energy observer on the shipped runs: its valve input or its chamber model?

    python scripts/ch4_observer_input_causes.py [RUN ...]   (default: the four Ch. IV sensors runs)

The observer's model (Ch. IV eq. 22, :func:`pipeline.observe.energy.energy_observer_chemofluidic`) is
replayed in 0.5 s windows, each started at the emulator's true chamber pressures, and compared with the
true pressures (kPa RMS over all windows), fed (1) the measured spool's area with the rig's constant C_e
(the dissertation's input), (2) the packaged identified valve model (ours), (3) the truth's effective
area (C_e(opening) and tube loss included: a perfect valve input), and (4)-(5) input (1) with the
observer's eq. (44) chamber loss halved and removed.  Reads the truth channels: a diagnosis on emulated
logs, not something the pipeline does.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pipeline.condition.derivatives import estimate_derivatives
from pipeline.ingest import read_log
from pipeline.observe.energy import energy_observer_chemofluidic
from pipeline.observe.valve_input import (observer_valve_area, packaged_valve_model_path, read_valve_model,
                                          spool_positions_to_area)
from pipeline.physics.params import load_rig

RUNS = ("chemo_sine_0p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_2hz_sensors", "chemo_square_0p5hz_sensors")
WINDOW = 0.5


def windowed_rms(log, rig, area) -> float:
    t = log.time
    x = log.channel("position")
    v, _, _ = estimate_derivatives(t, x, "auto")
    pr = log.channel("pressure_reservoir")
    pa_t, pb_t = log.channel("truth/pressure_a"), log.channel("truth/pressure_b")
    errors = []
    for start in np.arange(0.0, t[-1] - WINDOW / 2, WINDOW):
        k = (t >= start) & (t < start + WINDOW)
        pa, pb = energy_observer_chemofluidic(t[k], x[k], v[k], area[k], pr[k], rig,
                                              initial_pressure=(pa_t[k][0], pb_t[k][0]))
        errors.append(np.r_[pa - pa_t[k], pb - pb_t[k]])
    return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


def main(runs: list[str]) -> None:
    rig = load_rig("ch4_centralized")
    ours = read_valve_model(packaged_valve_model_path("ch4_centralized"))
    loss = rig.products.chamber_heat_loss
    print("run | constant C_e (dissertation) | identified model (ours) | truth's effective area | "
          "C_e, eq. 44 loss / 2 | C_e, no eq. 44 loss  [kPa RMS, 0.5 s windows from the true pressures]")
    for name in runs:
        log = read_log(Path("datasets") / f"{name}.mcap")
        measured = spool_positions_to_area(log.channel("spool_position"), rig.valve)
        cells = [windowed_rms(log, rig, measured), windowed_rms(log, rig, observer_valve_area(measured, rig, ours)),
                 windowed_rms(log, rig, log.channel("truth/valve_area") / rig.valve.discharge_coefficient)]
        for factor in (0.5, 0.0):
            less = rig._replace(products=rig.products._replace(chamber_heat_loss=loss * factor))
            cells.append(windowed_rms(log, less, measured))
        print(name, "|", " | ".join(f"{c / 1e3:.1f}" for c in cells))


if __name__ == "__main__":
    main(sys.argv[1:] or list(RUNS))
