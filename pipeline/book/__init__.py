"""The dissertation figure book: ``python -m pipeline reproduce -o reports/dissertation``.

- :mod:`pipeline.book.claims`: ``claims.toml`` (package data, copied by hand from FIGURES.md) as records;
- :mod:`pipeline.book.evaluate`: each sub-claim against the runs' ``summary.json`` -> verdicts;
- :mod:`pipeline.book.build`: :func:`reproduce` (runs, evaluation, pages);
- :mod:`pipeline.book.pages`: the self-contained HTML pages (jinja2 + matplotlib, base64 PNG).
"""

from pipeline.book.build import BookResult, RunRecord, reproduce
from pipeline.book.claims import Claim, Family, load_claims
from pipeline.book.evaluate import NOT_MEASURED, NOT_REPRODUCED, PARTLY, REPRODUCED, evaluate_all, evaluate_family

__all__ = ["BookResult", "RunRecord", "reproduce", "Claim", "Family", "load_claims", "evaluate_all",
           "evaluate_family", "REPRODUCED", "NOT_REPRODUCED", "PARTLY", "NOT_MEASURED"]
