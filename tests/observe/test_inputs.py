"""Bad inputs to the offline observers raise BadInputError naming the problem."""

import numpy as np
import pytest

from _observe_sim import chemofluidic_rig, festo_rig
from pipeline.errors import BadInputError, PipelineError
from pipeline.observe import (energy_observer_chemofluidic, energy_observer_pneumatic,
                              force_error_observer_pneumatic, ukf_pneumatic)

N = 50


def _good():
    t = np.arange(N) * 1e-3
    return t, np.full(N, 0.07), np.zeros(N), np.zeros(N)


def _call(kind, t, x, v, area, ps, rig=None, **kw):
    if kind == "energy":
        return energy_observer_pneumatic(t, x, v, area, ps, rig or festo_rig(), **kw)
    if kind == "force":
        return force_error_observer_pneumatic(t, x, v, np.zeros_like(np.asarray(v, float)), area, ps,
                                              rig or festo_rig(), **kw)
    if kind == "chemo":
        return energy_observer_chemofluidic(t, x, v, area, ps, rig or chemofluidic_rig(), **kw)
    return ukf_pneumatic(t, x, area, ps, rig or festo_rig(), **kw)


KINDS = ["energy", "force", "chemo", "ukf"]


@pytest.mark.parametrize("kind", KINDS)
def test_good_inputs_run(kind):
    t, x, v, area = _good()
    pa, pb = _call(kind, t, x, v, area, 7e5)[:2]
    assert pa.shape == (N,) and np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case, match", [
    ("nan position", "position"),
    ("short area", "valve_area"),
    ("2-D time", "time"),
    ("time not increasing", "strictly increasing"),
    ("one sample", "at least 2"),
    ("negative supply", "supply_pressure|reservoir_pressure"),
    ("supply wrong length", "supply_pressure|reservoir_pressure"),
    ("bad initial", "initial_pressure"),
    ("wrong rig", "needs a"),
])
def test_bad_inputs_raise(kind, case, match):
    t, x, v, area = _good()
    ps, kw, rig = 7e5, {}, None
    if case == "nan position":
        x = x.copy()
        x[7] = np.nan
    elif case == "short area":
        area = area[:-1]
    elif case == "2-D time":
        t = t.reshape(5, 10)
    elif case == "time not increasing":
        t = t.copy()
        t[10] = t[9]
    elif case == "one sample":
        t, x, v, area = t[:1], x[:1], v[:1], area[:1]
    elif case == "negative supply":
        ps = -1.0
    elif case == "supply wrong length":
        ps = np.full(N + 1, 7e5)
    elif case == "bad initial":
        kw = {"initial_pressure": (2e5, -1.0)}
    elif case == "wrong rig":
        rig = chemofluidic_rig() if kind != "chemo" else festo_rig()
    if kind == "chemo" and case == "supply wrong length":
        match = "reservoir_pressure"
    with pytest.raises(BadInputError, match=match) as info:
        _call(kind, t, x, v, area, ps, rig=rig, **kw)
    assert isinstance(info.value, PipelineError)


def test_velocity_and_acceleration_are_checked_too():
    t, x, v, area = _good()
    bad = v.copy()
    bad[3] = np.inf
    with pytest.raises(BadInputError, match="velocity"):
        energy_observer_pneumatic(t, x, bad, area, 7e5, festo_rig())
    with pytest.raises(BadInputError, match="acceleration"):
        force_error_observer_pneumatic(t, x, v, bad, area, 7e5, festo_rig())
    with pytest.raises(BadInputError, match="gain_split"):
        force_error_observer_pneumatic(t, x, v, v, area, 7e5, festo_rig(), gain_split=2.0)
    rig = festo_rig()
    no_dead = rig._replace(cylinder=rig.cylinder._replace(dead_volume_a=0.0))
    with pytest.raises(BadInputError, match="dead volumes"):
        energy_observer_pneumatic(t, x, v, area, 7e5, no_dead)
