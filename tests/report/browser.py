"""Headless Chromium (Debian's ``chromium`` + ``chromium-driver``) driven by selenium, for the browser tests.

One :class:`Browser` per test module (starting Chromium costs ~2 s).  :meth:`Browser.check_page`
opens a local HTML file by its ``file://`` URL and returns a :class:`PageCheck` with what a
reader would hit: console errors, network requests leaving the page, images that did not load
or have no size on screen, the title, broken local links, and a full-page screenshot.

No selenium manager and no network: the driver and the browser are the fixed Debian paths,
and Chromium is started with the flags that keep it from phoning home (its background
connections are refused on this machine's closed network and would show up as noise).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")

#: Why the test cannot run here (shown as the skip reason, or the failure in CI).
INSTALL_HINT = (f"headless Chromium not found at {CHROMIUM}: install Debian's chromium and chromium-driver "
                "(apt-get install chromium chromium-driver) to run the browser test")

FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1280,900")

#: URL schemes a self-contained page may load from.
LOCAL_SCHEMES = frozenset({"file", "data", "blob", "about"})
#: Schemes that always leave the machine, whoever asked.
NETWORK_SCHEMES = frozenset({"http", "https", "ws", "wss", "ftp"})

# Every <img> with its load state and on-screen box, plus inline SVG figures (nbconvert's
# image/svg+xml output) with their box.
_IMAGES_JS = """
const out = [];
for (const img of document.images) {
  const r = img.getBoundingClientRect();
  out.push({kind: 'img', src: img.currentSrc || img.src || '', complete: img.complete,
            naturalWidth: img.naturalWidth, naturalHeight: img.naturalHeight,
            width: r.width, height: r.height, alt: img.alt || ''});
}
for (const svg of document.querySelectorAll('.jp-RenderedSVG > svg, .output_svg > svg, figure > svg')) {
  const r = svg.getBoundingClientRect();
  out.push({kind: 'svg', src: 'inline svg', complete: true, naturalWidth: r.width, naturalHeight: r.height,
            width: r.width, height: r.height, alt: ''});
}
return out;
"""

_PENDING_IMAGES_JS = "return Array.from(document.images).filter(i => !i.complete).length;"


def browser_missing() -> str | None:
    """None if the browser test can run here, else why not (the install hint)."""
    if not (CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK)):
        return INSTALL_HINT
    if not (CHROMEDRIVER.is_file() and os.access(CHROMEDRIVER, os.X_OK)):
        return INSTALL_HINT + f" (chromedriver missing at {CHROMEDRIVER})"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return INSTALL_HINT + " (and the selenium package: pip install -e '.[test]')"
    return None


@dataclass
class ImageState:
    """One figure on the page: ``kind`` 'img' or 'svg'; sizes in CSS pixels."""

    kind: str
    src: str
    complete: bool
    natural_width: float
    natural_height: float
    width: float
    height: float
    alt: str = ""

    @property
    def ok(self) -> bool:
        """Loaded (decoded, non-zero intrinsic size) and laid out with a non-zero box."""
        return (self.complete and self.natural_width > 0 and self.natural_height > 0
                and self.width > 0 and self.height > 0)

    def describe(self) -> str:
        src = self.src if len(self.src) < 90 else self.src[:60] + "..." + self.src[-20:]
        return (f"{self.kind} {src!r}: complete={self.complete}, natural={self.natural_width:g}x"
                f"{self.natural_height:g}, box={self.width:g}x{self.height:g}")


@dataclass
class PageCheck:
    """What :meth:`Browser.check_page` saw on one page."""

    path: Path
    url: str
    title: str
    console_errors: list[str] = field(default_factory=list)
    console_messages: list[str] = field(default_factory=list)
    network_requests: list[str] = field(default_factory=list)
    images: list[ImageState] = field(default_factory=list)
    broken_links: list[str] = field(default_factory=list)
    local_links: list[Path] = field(default_factory=list)
    screenshot: Path | None = None

    @property
    def bad_images(self) -> list[ImageState]:
        return [i for i in self.images if not i.ok]

    def problems(self, *, min_figures: int = 0) -> list[str]:
        """Every reason this page fails the browser test (empty: it passes)."""
        out = [f"console error: {m}" for m in self.console_errors]
        out += [f"network request leaves the page: {u}" for u in self.network_requests]
        out += [f"figure not loaded or zero size: {i.describe()}" for i in self.bad_images]
        out += [f"broken local link: {h}" for h in self.broken_links]
        if not self.title.strip():
            out.append("page has no <title>")
        if len(self.images) < min_figures:
            out.append(f"expected at least {min_figures} figure(s), found {len(self.images)}")
        return out


def _short(url: str) -> str:
    return url if len(url) < 120 else url[:100] + "..."


class Browser:
    """A headless Chromium with console and performance (network) logging; use as a context manager."""

    def __init__(self, *, page_timeout: float = 60.0) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        self._profile = tempfile.mkdtemp(prefix="pipeline-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = str(CHROMIUM)
        for flag in FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={self._profile}")
        options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
        try:
            self.driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
        except Exception:
            shutil.rmtree(self._profile, ignore_errors=True)
            raise
        self.driver.set_page_load_timeout(page_timeout)
        self.page_timeout = page_timeout

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self._profile, ignore_errors=True)

    def _drain_logs(self) -> None:
        for kind in ("browser", "performance"):
            self.driver.get_log(kind)

    def _requests(self) -> list[str]:
        """URLs of requests that leave the page (performance log, since the last drain)."""
        bad = []
        for entry in self.driver.get_log("performance"):
            msg = json.loads(entry["message"])["message"]
            method = msg.get("method", "")
            params = msg.get("params", {})
            if method == "Network.requestWillBeSent":
                url = params.get("request", {}).get("url", "")
                document = params.get("documentURL", "")
            elif method == "Network.webSocketCreated":
                url, document = params.get("url", ""), ""
            else:
                continue
            scheme = urlparse(url).scheme.lower()
            # Any request to the network is a leak, whoever made it; from our own (file:) page
            # anything that is not local counts too (chrome://, filesystem:, ...).
            if scheme in NETWORK_SCHEMES or (document.startswith("file:") and scheme not in LOCAL_SCHEMES):
                bad.append(_short(url))
        return sorted(set(bad))

    def _wait_for_images(self, deadline: float) -> None:
        while time.monotonic() < deadline:
            if self.driver.execute_script(_PENDING_IMAGES_JS) == 0:
                return
            time.sleep(0.1)

    def _links(self, path: Path) -> tuple[list[Path], list[str]]:
        """(existing local files linked from the page, hrefs to local files that do not exist)."""
        hrefs = self.driver.execute_script(
            "return Array.from(document.querySelectorAll('a[href]')).map(a => a.href);")
        found, broken = [], []
        for href in hrefs:
            parsed = urlparse(href)
            if parsed.scheme != "file":
                continue
            target = Path(unquote(parsed.path))
            if target == path:
                continue  # an in-page anchor (#...)
            (found if target.exists() else broken).append(target if target.exists() else href)
        return sorted(set(found)), sorted(set(broken))

    def screenshot(self, target: Path) -> Path:
        """Full-page PNG (the whole scroll height, not just the window) at ``target``."""
        metrics = self.driver.execute_cdp_cmd("Page.getLayoutMetrics", {})
        size = metrics.get("cssContentSize") or metrics["contentSize"]
        # Chromium caps a capture at 16384 px a side; a taller page is cut (and said so).
        width = min(max(1.0, float(size["width"])), 16384.0)
        height = min(max(1.0, float(size["height"])), 16384.0)
        shot = self.driver.execute_cdp_cmd("Page.captureScreenshot", {
            "format": "png", "captureBeyondViewport": True, "fromSurface": True,
            "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 1}})
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_bytes(base64.b64decode(shot["data"]))
        os.replace(tmp, target)
        return target

    def check_page(self, path: str | os.PathLike, screenshot: str | os.PathLike | None = None) -> PageCheck:
        """Open ``path`` (a local HTML file) and record everything :class:`PageCheck` holds."""
        page = Path(path).resolve()
        if not page.is_file():
            raise FileNotFoundError(f"no page to open: {page}")
        url = page.as_uri()
        deadline = time.monotonic() + self.page_timeout
        self.driver.get("about:blank")
        self._drain_logs()
        self.driver.get(url)  # returns once the load event has fired (lazy images may still be pending)
        # Scroll through a window at a time so that anything loaded lazily (loading="lazy") is
        # asked for, then back to the top for the screenshot.
        height = int(self.driver.execute_script("return document.documentElement.scrollHeight;") or 0)
        step = max(200, int(self.driver.execute_script("return window.innerHeight;") or 800))
        for y in range(step, height + step, step):
            self.driver.execute_script(f"window.scrollTo(0, {y});")
        self._wait_for_images(deadline)
        self.driver.execute_script("window.scrollTo(0, 0);")
        images = [ImageState(kind=i["kind"], src=i["src"], complete=bool(i["complete"]),
                             natural_width=float(i["naturalWidth"]), natural_height=float(i["naturalHeight"]),
                             width=float(i["width"]), height=float(i["height"]), alt=i["alt"])
                  for i in self.driver.execute_script(_IMAGES_JS)]
        found, broken = self._links(page)
        check = PageCheck(path=page, url=url, title=self.driver.title or "", images=images,
                          local_links=found, broken_links=broken)
        shot = Path(screenshot) if screenshot is not None else None
        if shot is not None:
            check.screenshot = self.screenshot(shot)
        logs = self.driver.get_log("browser")
        check.console_messages = [f"[{e['level']}] {e['message']}" for e in logs]
        check.console_errors = [e["message"] for e in logs if e["level"] == "SEVERE"]
        check.network_requests = self._requests()
        return check
