"""Small HTML helpers shared by the run report, the figure book and the batch index (no JavaScript, no CDN)."""

from __future__ import annotations

import base64
import html
import io
from typing import Any

import pandas as pd

#: Cell texts that get a colour class (see report/notebooks/templates/offline/index.html.j2).
VERDICT_CLASSES = {"PASS": "pass", "FAIL": "fail", "skipped": "skip", "SKIP": "skip",
                   "REPRODUCED": "pass", "NOT REPRODUCED": "fail", "PARTLY": "skip"}


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "<td>-</td>"
    text = str(value)
    cls = VERDICT_CLASSES.get(text)
    attr = f' class="{cls}"' if cls else ""
    return f"<td{attr}>{html.escape(text)}</td>"


def table_html(frame: pd.DataFrame, table_id: str | None = None) -> str:
    """``frame`` as a plain HTML table (class ``report``), every cell escaped, verdict cells classed.

    Deterministic (no random ids, unlike pandas' Styler), so that equal inputs give byte-identical pages.
    """
    ident = f' id="{html.escape(table_id)}"' if table_id else ""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    rows = ["<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in frame.itertuples(index=False, name=None)]
    return f'<table class="report"{ident}><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def png_data_uri(figure: Any, dpi: int = 90) -> str:
    """A matplotlib figure as a ``data:image/png;base64,...`` URI (embedded, so the page needs no other file)."""
    buf = io.BytesIO()
    # no timestamp metadata: equal figures give equal bytes
    figure.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


__all__ = ["VERDICT_CLASSES", "png_data_uri", "table_html"]
