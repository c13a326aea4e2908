"""Ch. II sensitivity: each emulator effect alone / removed, NRMSE of eq. (44) and of our wall heat model.

    python scripts/sensitivity_ch2.py ch2_cyl_1in_pulses [more experiments]

For every experiment: the truth with all effects, with none, and with each effect of
``ValidationTruthEffects.SWITCHES`` alone and removed, each replayed by the dissertation's model
(eq. 44) and by ours (``pipeline.replay.wall_heat`` with the packaged identified model of the rig: h, G_0 and the bed state).
Prints one markdown row per effect (docs/IDENTIFICATION.md quotes the table of ch2_cyl_1in_pulses).
"""

from __future__ import annotations

import dataclasses
import sys

from pipeline.emulate import validation
from pipeline.emulate.catalogue import find
from pipeline.physics.params import load_rig
from pipeline.replay.identify_heat import _replay, read_wall_heat, single_volume_run
from pipeline.replay.models import prediction_metrics, replay_single_volume
from pathlib import Path


def main(names: list[str]) -> int:
    effects = validation.ValidationTruthEffects
    for name in names:
        exp = find(name)
        rig = load_rig(exp.rig)
        h = read_wall_heat(Path(validation.__file__).parents[1] / "replay" / f"wall_heat_{rig.name}.toml")

        def score(eff) -> str:
            run = single_volume_run(validation.simulate(exp, eff), rig, name)
            ours = prediction_metrics(_replay(run, rig, h), run.measured)["nrmse"]
            p44, _ = replay_single_volume(run.time, run.inlet, run.tank, rig, volume=run.volume,
                                          volume_rate=run.volume_rate, exhaust_valve=run.exhaust,
                                          initial_pressure=run.initial_pressure)
            return f"{100 * prediction_metrics(p44, run.measured)['nrmse']:.1f} % / {100 * ours:.1f} %"

        print(f"{name} ({h}); alone and removed: eq. (44) / ours")
        print(f"| all effects on | {score(effects())} | |\n| none | {score(effects.none())} | |")
        for switch in effects.SWITCHES:
            print(f"| {switch} | {score(effects.only(switch))} | {score(dataclasses.replace(effects(), **{switch: 0.0}))} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] or ["ch2_cyl_1in_pulses"]))
