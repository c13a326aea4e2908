"""Errors of the report stage."""

from __future__ import annotations

from pipeline.errors import EXIT_INTERNAL, PipelineError


class ReportError(PipelineError):
    """A report could not be rendered (template missing, a notebook cell failed, the export failed).

    Exit code 3: the inputs were fine (the summary and derived data are written by ``run``), so a failing
    report is our bug or a broken installation, not bad input.
    """

    exit_code = EXIT_INTERNAL


class TemplateNotFoundError(ReportError):
    """A notebook template is not where the package looks for it."""
