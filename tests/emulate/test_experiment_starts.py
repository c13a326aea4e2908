"""Issue 13: every observer experiment starts the observer from a wrong pressure; the 3-11 sweeps.

Checked on the shipped datasets (built by ``simulate --all``) so no experiment is re-simulated.
"""

from pathlib import Path

import pytest

from pipeline.emulate import chemofluidic as ch
from pipeline.emulate import pneumatic as pn
from pipeline.emulate.catalogue import catalogue
from pipeline.logformat.mcap_native import read_mcap_native
from pipeline.physics.load import pneumatic_force
from pipeline.physics.params import load_rig

DATASETS = Path(__file__).parents[2] / "datasets"


def _first(name: str, channel: str) -> float:
    return float(read_mcap_native(DATASETS / f"{name}.mcap").data[channel].iloc[0])


def test_fig_3_4_run_starts_at_the_texts_475_kpa_at_rest():
    pa, pb = _first("pneu_sine_2hz_sensors", "truth/pressure_a"), _first("pneu_sine_2hz_sensors", "truth/pressure_b")
    assert pa == pytest.approx(475e3, abs=0.1)
    rig = load_rig("festo_slt20")
    assert abs(pneumatic_force(pa, pb, rig.atmospheric_pressure, rig.cylinder)) < 0.05  # N, at rest (scatter-free areas)
    assert _first("pneu_sine_2hz_sensors", "estimate/pressure_a") == pn.OBSERVER_INITIAL_PRESSURE


@pytest.mark.parametrize("exp", [e for e in catalogue() if e.kind == "chemofluidic_servo"], ids=lambda e: e.name)
def test_chemofluidic_observer_starts_wrong(exp):
    pa = _first(exp.name, "truth/pressure_a")
    assert pa == pytest.approx(ch.INITIAL_CHAMBER_PRESSURE_A, abs=0.1)
    assert _first(exp.name, "estimate/pressure_a") == ch.OBSERVER_INITIAL_PRESSURE
    assert pa - ch.OBSERVER_INITIAL_PRESSURE > 3e5


def test_two_sweeps_for_3_11():
    sweeps = {e.name: e for e in catalogue() if "3-11" in e.figures}
    assert sorted(sweeps) == ["pneu_sweep_30mm_observer", "pneu_sweep_observer"]
    assert sweeps["pneu_sweep_observer"].settings["amplitude"] == 0.010
    assert sweeps["pneu_sweep_30mm_observer"].settings["amplitude"] == 0.030
