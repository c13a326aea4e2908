"""Standalone rig files for a lab's own rig: commented templates, and where a log's rig comes from.

``python -m pipeline rig-template pneumatic|chemofluidic`` prints :func:`rig_template`:
a complete rig file (no ``base``; every value with its unit and a comment),
loadable by :func:`pipeline.physics.params.load_rig` as it is, to be filled in
with the lab's numbers and then given to ``run``/``identify`` as ``--params FILE``
or named in the ingest rig config (``[rig] parameters = "my_rig.toml"``, a path
relative to that config file).

:func:`rig_reference` decides which rig a log is audited with: an explicit
``--params`` file, else the config's ``parameters`` file, else the rig name the
log's metadata carries (a packaged rig).  :data:`NO_RIG_HELP` is appended to
every "no rig" error so that it says how to give one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Rig kinds with a template.
TEMPLATE_KINDS = ("pneumatic", "chemofluidic")
_TEMPLATES = Path(__file__).resolve().parent / "templates"

#: How to give a rig (appended to every "no rig" message).
NO_RIG_HELP = ("give one with --params FILE (a rig file: `python -m pipeline rig-template pneumatic > my_rig.toml` "
               "prints a template to fill in; `rig-template chemofluidic` for an H2O2 rig) or name it in the log's "
               "rig config: [rig] parameters = \"my_rig.toml\"; packaged rigs: festo_slt20, ch2_vessel, "
               "ch2_cylinder, ch4_centralized")


def template_path(kind: str) -> Path:
    """The template file of ``kind`` (``pneumatic`` or ``chemofluidic``)."""
    from pipeline.errors import BadInputError

    if kind not in TEMPLATE_KINDS:
        raise BadInputError(f"no rig template {kind!r}; choose {' or '.join(TEMPLATE_KINDS)}")
    return _TEMPLATES / f"{kind}.toml"


def rig_template(kind: str) -> str:
    """The commented standalone rig file of ``kind`` as text."""
    return template_path(kind).read_text(encoding="utf-8")


def rig_reference(metadata: dict[str, Any], params: Any = None) -> tuple[Any, str] | None:
    """``(name or path, where it came from)`` of the rig to use, or None when nothing names one."""
    if params is not None:
        return params, "params"
    if metadata.get("rig_parameters"):
        return metadata["rig_parameters"], "rig config parameters"
    if metadata.get("rig"):
        return str(metadata["rig"]), "log metadata"
    return None


__all__ = ["NO_RIG_HELP", "TEMPLATE_KINDS", "rig_reference", "rig_template", "template_path"]
