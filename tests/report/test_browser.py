"""Reports and the figure book opened in a real browser (headless Chromium via selenium, file:// URLs).

Each page must: log no console error, make no request that leaves the page (only file: and
data: URLs: the reports are self-contained and open offline), show every figure loaded with a
non-zero size, have a title; a full-page screenshot of each is saved in the pytest tmp dir
(and copied to ``$PIPELINE_SCREENSHOTS`` when set).  Hand-made broken pages show that each
check can fail.

Without Debian's chromium + chromium-driver (or selenium) the tests skip with the install
hint; with ``CI_REQUIRE_BROWSER=1`` (set by ``.ci/run``) they fail instead.
"""

from __future__ import annotations

import base64
import os
import shutil
import struct
import zlib
from pathlib import Path

import pytest

from browser import INSTALL_HINT, Browser, PageCheck, browser_missing

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "datasets"
#: A short closed-loop servo run (8 s, pressure sensors: every observer, replay, tracking figures).
REPORT_DATASET = "pneu_sine_2hz_sensors.mcap"
#: A small figure family of the book (one 10 s Ch. II variable-stroke run: another kind of report).
BOOK_FAMILY = "2-9"


# --- fixtures -----------------------------------------------------------------------------------

def _unavailable(reason: str) -> None:
    """Skip with ``reason``, or fail when CI requires the browser test (``CI_REQUIRE_BROWSER=1``)."""
    if os.environ.get("CI_REQUIRE_BROWSER") == "1":
        pytest.fail(f"{reason} (CI_REQUIRE_BROWSER=1: the browser test must run, not skip)")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    reason = browser_missing()
    if reason:
        _unavailable(reason)
    with Browser() as b:
        yield b


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    return tmp_path_factory.mktemp("screenshots")


def _check(browser: Browser, page: Path, shots: Path, name: str) -> PageCheck:
    """Open ``page``, save its screenshot as ``name``.png (copied to $PIPELINE_SCREENSHOTS too)."""
    check = browser.check_page(page, screenshot=shots / f"{name}.png")
    assert check.screenshot is not None and check.screenshot.stat().st_size > 0
    paths = [check.screenshot]
    extra = os.environ.get("PIPELINE_SCREENSHOTS")
    if extra:
        Path(extra).mkdir(parents=True, exist_ok=True)
        paths.append(Path(shutil.copy2(check.screenshot, Path(extra) / check.screenshot.name)))
    print(f"screenshot of {page}: " + ", ".join(str(p) for p in paths))
    return check


def _assert_clean(check: PageCheck, *, min_figures: int) -> None:
    problems = check.problems(min_figures=min_figures)
    assert not problems, f"{check.path} in Chromium:\n  " + "\n  ".join(problems)


# --- hand-made pages: the checks pass on a good page and fail on each kind of broken one ---------

def _png(width: int = 40, height: int = 20) -> bytes:
    """A small valid RGB PNG (a gradient), built by hand so that no plotting library is needed."""
    rows = b"".join(b"\x00" + bytes(v for x in range(width) for v in (x * 6 % 256, y * 12 % 256, 128))
                    for y in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows))
            + chunk(b"IEND", b""))


DATA_PNG = "data:image/png;base64," + base64.b64encode(_png()).decode("ascii")


def _page(folder: Path, name: str, body: str, title: str = "Hand-made report") -> Path:
    path = folder / f"{name}.html"
    head = f"<title>{title}</title>" if title else ""
    path.write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'>{head}</head><body>{body}</body></html>",
                    encoding="utf-8")
    return path


GOOD_BODY = f"<h1>Run</h1><img src='{DATA_PNG}' alt='pressure'><a href='#top'>top</a><a href='good.html'>self</a>"

BROKEN = {
    # name: (body, title, a fragment of the problem that must be reported)
    "console_error": (GOOD_BODY + "<script>console.error('figure failed to render')</script>", "t",
                      "console error: "),
    "script_exception": (GOOD_BODY + "<script>undefinedFunction()</script>", "t", "undefinedFunction"),
    "missing_image": (GOOD_BODY + "<img src='no_such_figure.png'>", "t", "no_such_figure.png"),
    "http_image": (GOOD_BODY + "<img src='http://example.invalid/figure.png'>", "t",
                   "network request leaves the page: http://example.invalid/figure.png"),
    "cdn_script": (GOOD_BODY + "<script src='https://cdn.example.invalid/require.min.js'></script>", "t",
                   "network request leaves the page: https://cdn.example.invalid/require.min.js"),
    "lazy_missing_image": ("<div style='height:5000px'>tall</div>" + GOOD_BODY
                           + "<img loading='lazy' src='lazy_missing.png' width='10' height='10'>", "t",
                           "lazy_missing.png"),
    "hidden_image": (GOOD_BODY + f"<img src='{DATA_PNG}' style='display:none'>", "t", "box=0x0"),
    "no_title": (GOOD_BODY, "", "page has no <title>"),
    "broken_link": (GOOD_BODY + "<a href='runs/missing/report.html'>report</a>", "t",
                    "broken local link: file://"),
}


@pytest.fixture(scope="module")
def hand_made(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hand_made")
    pages = {"good": _page(folder, "good", GOOD_BODY)}
    for name, (body, title, _) in BROKEN.items():
        pages[name] = _page(folder, name, body, title)
    return pages


def test_good_hand_made_page_passes(browser, hand_made, shots):
    check = _check(browser, hand_made["good"], shots, "hand_made_good")
    _assert_clean(check, min_figures=1)
    assert [i.kind for i in check.images] == ["img"]
    assert check.images[0].natural_width == 40 and check.images[0].width == 40
    assert check.title == "Hand-made report"
    assert check.network_requests == []


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_page_is_caught(browser, hand_made, shots, name):
    _, _, expected = BROKEN[name]
    check = _check(browser, hand_made[name], shots, f"hand_made_{name}")
    problems = check.problems(min_figures=1)
    assert any(expected in p for p in problems), f"{name}: expected {expected!r} among {problems}"


def test_screenshot_is_full_page(browser, tmp_path, shots):
    # the figure at the bottom is loaded lazily: the check scrolls through the page so that it loads
    tall = _page(tmp_path, "tall", f"<div style='height:3000px'>tall</div><img loading='lazy' src='{DATA_PNG}'>")
    check = _check(browser, tall, shots, "hand_made_tall")
    _assert_clean(check, min_figures=1)
    png = check.screenshot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert height > 3000 > width  # the whole scroll height, not the 900 px window


def test_too_few_figures_is_caught(browser, hand_made, shots):
    check = _check(browser, hand_made["good"], shots, "hand_made_good_again")
    assert check.problems(min_figures=2) == ["expected at least 2 figure(s), found 1"]


def test_missing_browser_skips_locally_and_fails_in_ci(monkeypatch, tmp_path):
    import browser as browser_module

    monkeypatch.setattr(browser_module, "CHROMIUM", tmp_path / "no-chromium")
    reason = browser_missing()
    assert reason == INSTALL_HINT
    assert "apt-get install chromium chromium-driver" in reason and "/usr/bin/chromium" in reason
    monkeypatch.delenv("CI_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="chromium-driver"):
        _unavailable(reason)
    monkeypatch.setenv("CI_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="CI_REQUIRE_BROWSER=1"):
        _unavailable(reason)


# --- the real pages: a per-log report and the figure book ----------------------------------------

@pytest.fixture(scope="module")
def run_report(tmp_path_factory):
    """``run_log`` (report on, the default) on a short closed-loop servo log: (run folder, summary)."""
    from pipeline.run import run_log

    out = tmp_path_factory.mktemp("run") / "out"
    result = run_log(DATASETS / REPORT_DATASET, out)
    assert result.summary["outputs"]["report"] == "report.html"
    return out, result.summary


@pytest.fixture(scope="module")
def book(tmp_path_factory):
    """The figure book restricted to one small family (its runs with their reports)."""
    from pipeline.book import reproduce

    out = tmp_path_factory.mktemp("book") / "dissertation"
    reproduce(out, DATASETS, workers=1, families=[BOOK_FAMILY])  # in this process: no pool start-up
    return out


def _expected_figures(run_dir: Path, summary: dict) -> int:
    """How many figures the report is meant to show (the figures module's own choice for this run)."""
    import matplotlib.pyplot as plt

    from pipeline.report import figures

    made = figures.report_figures(summary, figures.load_derived(run_dir))
    for fig in made:
        plt.close(fig.figure)
    return len(made)


def test_run_report_in_browser(browser, run_report, shots):
    run_dir, summary = run_report
    expected = _expected_figures(run_dir, summary)
    assert expected >= 3, "a closed-loop servo run with pressure sensors has observer, position and replay figures"
    check = _check(browser, run_dir / "report.html", shots, "run_report")
    _assert_clean(check, min_figures=expected)


def test_book_index_and_family_page_in_browser(browser, book, shots):
    index = _check(browser, book / "index.html", shots, "book_index")
    _assert_clean(index, min_figures=0)
    pages = [p for p in index.local_links if p.suffix == ".html" and p.parent == book]
    assert pages, f"the index links to no family page: {index.local_links}"
    family = _check(browser, pages[0], shots, f"book_{pages[0].stem}")
    _assert_clean(family, min_figures=1)
    reports = [p for p in family.local_links if p.name == "report.html"]
    assert reports, f"family page {pages[0].name} links to no per-log report: {family.local_links}"
    # a linked per-log report, of another kind than the servo run above (Ch. II variable stroke)
    report = _check(browser, reports[0], shots, f"book_report_{reports[0].parent.name}")
    _assert_clean(report, min_figures=1)


# --- the batch index's sort script, clicked in the browser ------------------------------------------

def test_batch_index_sorts_on_click(browser, tmp_path):
    """Failures first on load; a click on a metric header sorts numerically (blanks last), a second reverses."""
    from selenium.webdriver.common.by import By

    from pipeline.batch.index import write_index

    def log(key, state, rms):
        return {"input": f"/x/{key}.mcap", "name": f"{key}.mcap", "key": key, "sha256": None, "state": state,
                "reused": False, "status": {"passed": 0, "failed": 1, "error": 2}[state],
                "error": {"type": "BadInputError", "message": "bad"} if state == "error" else None,
                "rig": "festo_slt20", "experiment": key, "mode": "sensors", "kind": "pneumatic_servo",
                "completeness": "complete", "warnings": [], "criteria": [],
                "metrics": {} if rms is None else {"tracking_rms": rms},
                "report": None, "summary": None, "seconds": 1.0, "peak_rss_bytes": None}

    logs = [log("a_pass", "passed", 2.0e-3), log("b_fail", "failed", 10.0e-3), log("c_pass", "passed", 0.5e-3),
            log("d_err", "error", None), log("e_pass", "passed", 1.0e-3)]
    summary = {"schema_version": "1.0", "kind": "pipeline-batch", "software_version": "0.1.0",
               "started": "2026-12-12T01:00:00Z", "finished": "2026-12-12T02:00:00Z", "status": 2,
               "counts": {"passed": 3, "failed": 1, "error": 1, "skipped": 0, "total": 5}, "options": {},
               "logs": logs}
    import json

    (tmp_path / "summary.json").write_text(json.dumps(summary))  # the index links it (the runner writes it first)
    page = write_index(tmp_path, summary, None)
    check = browser.check_page(page)
    assert not check.problems(), check.problems()
    driver = browser.driver

    def order():
        rows = driver.find_elements(By.CSS_SELECTOR, "table#logs tbody tr")
        return [r.find_elements(By.TAG_NAME, "td")[0].text.split()[0].removesuffix(".mcap") for r in rows]

    assert order()[:2] == ["d_err", "b_fail"]  # failures first, errors before failed criteria
    headers = driver.find_elements(By.CSS_SELECTOR, "table#logs thead th")
    rms = next(h for h in headers if h.text.startswith("tracking_rms"))
    rms.click()
    assert order() == ["c_pass", "e_pass", "a_pass", "b_fail", "d_err"]  # 0.5 < 1 < 2 < 10 mm, blank last
    rms.click()
    assert order()[:4] == ["b_fail", "a_pass", "e_pass", "c_pass"]  # reversed; the blank stays out of the way
