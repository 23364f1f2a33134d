"""The HTML report opened in headless Chromium: its DOM has the tables and images, and it paints."""

import shutil
import subprocess

import cv2
import numpy as np
import pytest

from test_report_html import MAGENTA, parse, sample_report
from validation.report_html import VIRIDIS, write_report_html

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not on PATH "
                                "(Debian: apt-get install chromium); the browser check is skipped")


def _chromium(tmp_path, *args: str) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
           f"--user-data-dir={tmp_path / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, cwd=tmp_path)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("browser")
    write_report_html(tmp / "report.html", sample_report())
    return tmp, (tmp / "report.html").as_uri()


def test_dom_has_the_tables_and_images(page):
    tmp, url = page
    run = _chromium(tmp, "--dump-dom", url)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = parse(run.stdout)
    written = parse((tmp / "report.html").read_text(encoding="utf-8"))
    assert len(dom.tables) == len(written.tables) >= 4
    assert [len(t["rows"]) for t in dom.tables] == [len(t["rows"]) for t in written.tables]
    assert len(dom.images) == 4 and all(i["src"].startswith("data:image/png") for i in dom.images)
    assert dom.tags.count("svg") == written.tags.count("svg") >= 3   # 2 plots + a colour bar


def test_screenshot_shows_the_page_with_its_images(page):
    tmp, url = page
    shot = tmp / "shot.png"
    run = _chromium(tmp, "--window-size=1280,1800", f"--screenshot={shot}", url)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    img = cv2.cvtColor(cv2.imread(str(shot), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert img.shape[:2] == (1800, 1280)
    assert img.std() > 20                                            # not a blank page
    # the magenta swatch (32 x 24 px shown at 192 x 144) painted with its exact colour
    magenta = np.all(img == MAGENTA, axis=2).sum()
    assert magenta > 0.9 * 192 * 144, magenta
    # the heat maps painted viridis colours (dark end: the low errors of "improved")
    dark = np.all(np.abs(img.astype(int) - VIRIDIS[:40].mean(axis=0)) < 40, axis=2).sum()
    assert dark > 5000, dark
