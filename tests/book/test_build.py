"""reproduce() on two small families: pages written, links resolve, offline, images decode, bad input."""

from __future__ import annotations

import base64
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

from pipeline.book import NOT_REPRODUCED, REPRODUCED, reproduce
from pipeline.book.pages import page_name, render_book
from pipeline.errors import BadInputError

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "datasets"
#: Two families with one short run each: Fig. 2-5 (water calibration, reproduced) and 3-11 (sweep, not).
FAMILIES = ["2-5", "3-11"]
PNG = b"\x89PNG\r\n\x1a\n"


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.images: list[str] = []
        self.title = ""
        self._in_title = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag == "img":
            self.images.append(a.get("src") or "")
        self._in_title = tag == "title"

    def handle_data(self, data):
        if self._in_title:
            self.title += data

    def handle_endtag(self, tag):
        self._in_title = False


@pytest.fixture(scope="module")
def book(tmp_path_factory):
    out = tmp_path_factory.mktemp("book") / "dissertation"
    seen = []
    result = reproduce(out, DATASETS, workers=2, families=FAMILIES, progress=lambda *a: seen.append(a))
    return out, result, seen


def _parse(path: Path) -> _Refs:
    refs = _Refs()
    refs.feed(path.read_text(encoding="utf-8"))
    return refs


def test_index_and_pages_written(book):
    out, result, seen = book
    assert result.index == out / "index.html" and result.index.is_file()
    assert sorted(result.pages) == sorted(FAMILIES)
    assert all(p.is_file() for p in result.pages.values())
    assert sorted(result.runs) == ["ch2_water_calibration", "pneu_sweep_30mm_observer", "pneu_sweep_observer"]
    assert all(r.error is None for r in result.runs.values())
    assert [a[0] for a in seen].count("run") == 3 and [a[0] for a in seen].count("page") == 2
    assert not list(out.glob(".tmp-*")), "temporary build folder left behind"
    verdicts = {f.family.id: f.verdict for f in result.families}
    assert verdicts == {"2-5": REPRODUCED, "3-11": NOT_REPRODUCED}
    assert set(result.timings) >= {"runs", "evaluate", "pages", "total"}


def test_links_resolve_and_pages_are_offline(book):
    out, result, _ = book
    pages = [result.index, *result.pages.values()]
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert not re.search(r"https?://", text), f"{page.name} references the network"
        assert "<script" not in text
        refs = _parse(page)
        assert refs.title.strip()
        for href in refs.links:
            target = (page.parent / href).resolve()
            assert target.is_file(), f"{page.name}: link {href} does not resolve"
    index_links = set(_parse(result.index).links)
    assert {"2-5.html", "3-11.html"} <= index_links
    # each family page links to the per-log report (or summary) of its run
    sweep_links = _parse(result.pages["3-11"]).links
    assert any(h.startswith("runs/pneu_sweep_observer/") for h in sweep_links)


def test_images_are_embedded_pngs(book):
    _, result, _ = book
    for fid, page in result.pages.items():
        images = _parse(page).images
        assert len(images) >= 2, f"{fid}: the claim chart and at least one figure of ours"
        for src in images:
            assert src.startswith("data:image/png;base64,"), src[:40]
            assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG


def test_page_numbers_are_the_summaries(book):
    out, result, _ = book
    summary = json.loads((out / "runs" / "ch2_water_calibration" / "summary.json").read_text())
    cd = summary["metrics"]["replay"]["water_calibration"]["cd_fit"]
    text = result.pages["2-5"].read_text(encoding="utf-8")
    assert f"{cd:.3g}" in text and "REPRODUCED" in text


def test_pages_are_deterministic(book):
    out, result, _ = book
    again = render_book(result.families, result.runs, out)
    # the index and one page per family, every one written by reproduce()
    assert set(again) == {"index.html"} | {page_name(f) for f in FAMILIES}
    for name, html in again.items():
        assert (out / name).read_text(encoding="utf-8") == html, name


def test_bad_input(tmp_path):
    with pytest.raises(BadInputError, match="no such folder"):
        reproduce(tmp_path / "out", tmp_path / "nope", families=["2-5"])
    empty = tmp_path / "datasets"
    empty.mkdir()
    with pytest.raises(BadInputError, match="manifest.json"):
        reproduce(tmp_path / "out", empty, families=["2-5"])
    (empty / "manifest.json").write_text(json.dumps({"datasets": [
        {"experiment": "ch2_water_calibration", "files": {"mcap": {"file": "ch2_water_calibration.mcap"}}}]}))
    with pytest.raises(BadInputError, match="missing"):
        reproduce(tmp_path / "out", empty, families=["2-5"])
    shutil.copy(DATASETS / "ch2_water_calibration.mcap", empty)
    with pytest.raises(BadInputError, match="unknown figure family"):
        reproduce(tmp_path / "out", empty, families=["9-99"])


def test_cli_exit_codes(tmp_path, capsys):
    from pipeline.cli import main

    assert main(["reproduce", "-o", str(tmp_path / "b"), "--datasets", str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err
