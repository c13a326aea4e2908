"""rig-template: the printed pneumatic and chemofluidic templates are complete, standalone rig files."""

from __future__ import annotations

import pytest

from pipeline.cli import main
from pipeline.errors import BadInputError
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.physics.rig_template import NO_RIG_HELP, rig_reference, rig_template


@pytest.mark.parametrize("kind, cls", [("pneumatic", PneumaticRig), ("chemofluidic", ChemofluidicRig)])
def test_printed_template_loads_as_a_standalone_rig(tmp_path, capsys, kind, cls):
    assert main(["rig-template", kind]) == 0
    text = capsys.readouterr().out
    assert text == rig_template(kind) and "base" not in [ln.split("=")[0].strip() for ln in text.splitlines()]
    path = tmp_path / "my_rig.toml"
    path.write_text(text)
    rig = load_rig(path)
    assert isinstance(rig, cls) and rig.name == f"my_{kind}_rig"
    assert sum(ln.count("#") > 0 for ln in text.splitlines() if "=" in ln) >= 0.8 * sum("=" in ln for ln in text.splitlines())


def test_rig_reference_order_and_help():
    assert rig_reference({"rig": "festo_slt20", "rig_parameters": "/a.toml"}, "/p.toml") == ("/p.toml", "params")
    assert rig_reference({"rig": "festo_slt20", "rig_parameters": "/a.toml"}) == ("/a.toml", "rig config parameters")
    assert rig_reference({"rig": "festo_slt20"}) == ("festo_slt20", "log metadata")
    assert rig_reference({}) is None
    assert "--params FILE" in NO_RIG_HELP and "rig-template" in NO_RIG_HELP and "parameters" in NO_RIG_HELP
    with pytest.raises(BadInputError, match="no rig template"):
        rig_template("hydraulic")


def test_a_rig_name_that_is_no_rig_says_how_to_give_one(tmp_path, capsys):
    log = tmp_path / "x.csv"
    log.write_text("time [s],position [m]\n" + "".join(f"{k / 100},{0.01 * k}\n" for k in range(50)))
    cfg = tmp_path / "c.toml"
    cfg.write_text('[rig]\nname = "lab_cylinder"\n')
    assert main(["inspect", str(log), "--config", str(cfg)]) == 0
    capsys.readouterr()
    assert main(["run", str(log), "--config", str(cfg), "-o", str(tmp_path / "o"), "--no-report"]) == 2
    err = capsys.readouterr().err
    assert "'lab_cylinder', which is no packaged rig and no file" in err and "--params FILE" in err
    bad = tmp_path / "c2.toml"
    bad.write_text('[rig]\nparameters = "missing.toml"\n')
    assert main(["inspect", str(log), "--config", str(bad)]) == 2
    assert "rig-template pneumatic" in capsys.readouterr().err
    assert main(["identify", str(log), "-o", str(tmp_path / "p.toml")]) == 2
    assert "--params FILE" in capsys.readouterr().err
