"""The HTML report opened in headless Chromium: its DOM has the headline, tables and images, the
crops paint in the first screen, and the search box filters the metric rows."""

import shutil
import subprocess

import cv2
import numpy as np
import pytest
from test_report_html import (
    BLUE,
    CYAN,
    HEADLINE,
    MAGENTA,
    ORANGE,
    decode,
    headline_table,
    images_of,
    parse,
    sample_report,
)

from validation.report.report_html import VIRIDIS, write_report_html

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


def _screenshot(tmp_path, url: str, height: int) -> np.ndarray:
    shot = tmp_path / f"shot{height}.png"
    run = _chromium(tmp_path, f"--window-size=1280,{height}", f"--screenshot={shot}", url)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    img = cv2.cvtColor(cv2.imread(str(shot), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert img.shape[:2] == (height, 1280)
    return img


def _painted(img: np.ndarray, colour) -> int:
    """How many screenshot pixels have exactly ``colour``."""
    return int(np.all(img == colour, axis=2).sum())


def test_dom_has_the_headline_tables_and_images(page):
    tmp, url = page
    run = _chromium(tmp, "--dump-dom", url)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = parse(run.stdout)
    written = parse((tmp / "report.html").read_text(encoding="utf-8"))
    assert len(dom.tables) == len(written.tables) >= 5
    assert [len(t["rows"]) for t in dom.tables] == [len(t["rows"]) for t in written.tables]
    headline = headline_table(dom)
    assert len(headline["rows"]) == len(HEADLINE["rows"])
    assert len(headline["columns"]) == 1 + len(HEADLINE["columns"])
    assert all(len(cells) == len(HEADLINE["columns"]) for cells in headline["rows"].values())
    assert dom.sections[0] == "headline"
    assert len(dom.images) == len(written.images) == 5 + 2 + 2 + 2   # crops, their maps, maps, renders
    assert all(i["src"].startswith("data:image/png") for i in dom.images)
    assert dom.tags.count("svg") == written.tags.count("svg") >= 4   # 2 plots + 2 colour bars
    assert all("hidden" not in a for a in dom.row_attrs.values())    # no filter without a hash


def test_first_screen_shows_the_crops(page):
    tmp, url = page
    img = _screenshot(tmp, url, 1100)
    # five 64 px crops shown at 192 px: the cyan one whole, the two checkerboards half orange,
    # half blue each; all within the first 1100 px, under the headline
    tile = 192 * 192
    assert _painted(img, CYAN) > 0.95 * tile, _painted(img, CYAN)
    for colour in (ORANGE, BLUE):
        assert _painted(img, colour) > 0.95 * tile, (colour, _painted(img, colour))
    rows = np.nonzero(np.all(img == CYAN, axis=2).any(axis=1))[0]
    assert rows.min() > 250                                          # below the headline table


def test_screenshot_shows_the_page_with_its_images(page):
    tmp, url = page
    img = _screenshot(tmp, url, 2600)
    assert img.std() > 20                                            # not a blank page
    # the magenta swatch (32 x 24 px shown at 192 x 144) painted with its exact colour
    magenta = _painted(img, MAGENTA)
    assert magenta > 0.9 * 192 * 144, magenta
    # the heat maps painted viridis colours (dark end: the low errors of "improved")
    dark = np.all(np.abs(img.astype(int) - VIRIDIS[:40].mean(axis=0)) < 40, axis=2).sum()
    assert dark > 5000, dark


def test_search_hash_filters_the_metric_rows(page):
    tmp, url = page
    words = ["angular", "MEDIAN"]                                    # every word, any case
    run = _chromium(tmp, "--dump-dom", url + "#search=" + "%20".join(words))
    assert run.returncode == 0, run.stderr[-2000:]
    dom = parse(run.stdout)
    metric_rows = {k: a for k, a in dom.row_attrs.items() if "data-metric" in a}
    matching = {k for k in metric_rows if all(w.lower() in k.lower() for w in words)}
    assert matching == {"normals.skin.angular_error_deg.median"}
    assert {k for k, a in metric_rows.items() if "hidden" not in a} == matching
    groups = {d["data-group"] + "/" + d["data-kind"]: d for d in dom.details}
    assert "open" in groups["normals/methods"] and "hidden" not in groups["normals/methods"]
    for name in ("markers/methods", "dataset/shared"):
        assert "hidden" in groups[name] and "open" not in groups[name]
    assert "1 of %d rows match" % len(metric_rows) in "".join(dom.text)


def test_the_runs_own_report_leads_with_the_headline_and_real_crops(tiny_run, tmp_path):
    """The page `facedetail run` wrote: in Chromium, the headline has the methods with none and
    the oracle last, and the relit crops of the first screen are pictures, not blanks."""
    out, res = tiny_run
    url = (out / "report" / "report.html").as_uri()
    run = _chromium(tmp_path, "--dump-dom", url)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = parse(run.stdout)
    head = headline_table(dom)
    assert head["columns"][1:] == [*res["methods"], "none", "oracle"]
    assert any("NDM error, wrinkles" in label for label in head["rows"])
    crops = images_of(dom, "crops")
    assert len(crops) >= len(res["methods"]) + 3            # truth, none, methods, oracle
    for img in crops:
        a = decode(img)
        assert a.std() > 5.0 and (a.mean(axis=2) > 20).mean() > 0.2, img.get("alt")
    shot = _screenshot(tmp_path, url, 1400)
    lower = shot[700:]                                    # the crops sit below the headline
    assert lower.std() > 20
