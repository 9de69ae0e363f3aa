"""The study report: one self-contained HTML file whose images decode, with the tables, the study
file and the versions; opened in headless Chromium where it is installed."""
import base64
import html.parser
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import pytest

import hevcpp
import hevcpp.study as hs

REPO = Path(__file__).resolve().parents[1]
STUDY = """
[study]
name = "report-check"
description = "one hybrid against both baselines"

[settings.dp]
soc_points = 41
control_points = 11

[settings.bo]
population = 4
generations = 2
seed_with_dp = false
refine = false

[baselines.conventional]
vehicles = { "parallel-ci" = "conventional-ci", "series-ci" = "conventional-ci" }

[baselines.stop-start]
vehicles = { "parallel-ci" = "conventional-ci-ss", "series-ci" = "conventional-ci-ss" }

[[cases]]
vehicles = ["conventional-ci", "conventional-ci-ss"]
cycles = ["nedc"]
methods = ["rule"]

[[cases]]
vehicles = ["parallel-ci", "series-ci"]
cycles = ["nedc"]
methods = ["rule", "dp", "bo"]
baselines = ["conventional", "stop-start"]

[[cases]]
name = "a coarser control time step"
vehicles = ["parallel-ci"]
cycles = ["nedc"]
methods = ["bo"]
hold_steps = 10
"""


class _Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.alts, self.tables, self.links, self.scripts, self.pre = [], [], 0, [], 0, []
        self._in_pre = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs.get("src", ""))
            self.alts.append(attrs.get("alt", ""))
        elif tag == "table":
            self.tables += 1
        elif tag in ("link", "script", "iframe"):
            self.scripts += 1
        elif tag == "pre":
            self._in_pre = True
            self.pre.append("")
        if tag in ("a", "link", "script") and (attrs.get("href") or attrs.get("src")):
            self.links.append(attrs.get("href") or attrs.get("src"))

    def handle_endtag(self, tag):
        if tag == "pre":
            self._in_pre = False

    def handle_data(self, data):
        if self._in_pre:
            self.pre[-1] += data


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    (folder / "study.toml").write_text(STUDY)
    assert hs.run(folder / "study.toml", folder / "out", executor="inline", progress=False).failed == 0
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-m", "hevcpp.study", "report", str(folder / "out")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    path = folder / "out" / "report.html"
    assert f"report written to {path}" in done.stdout
    return path


def test_the_report_is_one_file_whose_images_are_embedded_pngs(report):
    page = _Page()
    page.feed(report.read_text(encoding="utf-8"))
    # WTW bars, gaps to DP, time-step independence; per vehicle (4) its time history, operating points
    # and energy flow; the GA convergence of the hybrids' BO cases (2); the series car's OOP line (1)
    assert len(page.images) == 3 + 4 * 3 + 2 + 1
    alts = page.alts
    assert sum("GA convergence" in a for a in alts) == 2 and sum("optimal operating line" in a for a in alts) == 1
    assert sum("differ only in the control's time step" in a for a in alts) == 1
    for src in page.images:
        assert src.startswith("data:image/png;base64,"), src[:40]
        data = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        pixels = matplotlib.image.imread(io.BytesIO(data), format="png")
        assert pixels.shape[0] > 200 and pixels.shape[1] > 400
    assert page.scripts == 0 and page.links == [], "nothing is loaded from elsewhere"


def test_the_report_holds_the_tables_the_study_file_and_the_versions(report):
    text = report.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    assert page.tables >= 4  # reductions, Tab. 5.1, Tab. 5.2 forms, versions
    for title in ("Every case against its baselines", "Tab. 5.1 form", "Tab. 5.2 form"):
        assert title in text
    assert "ΔCO2 vs stop-start [%]" in text and "parallel-ci" in text
    assert any('name = "report-check"' in block for block in page.pre), "the study file is in the report"
    import numpy

    assert f"<td>numpy</td><td>{numpy.__version__}</td>" in text
    assert "9 cases stored: 9 finished, 0 failed" in text


def test_report_of_a_folder_without_results_is_an_input_error(tmp_path):
    done = subprocess.run([sys.executable, "-m", "hevcpp.study", "report", str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and "results.sqlite is missing" in done.stderr
    with pytest.raises(hevcpp.InputError, match="results.sqlite is missing"):
        hs.write_report(tmp_path)
    assert not (tmp_path / "report.html").exists()


CHECK = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(String(e.message || e.type)), true);
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const broken = images.filter(i => !(i.complete && i.naturalWidth > 0)).length;
  const div = document.createElement("div");
  div.id = "check";
  div.textContent = `images=${images.length} broken=${broken} errors=${window.__errors.length}`;
  document.body.appendChild(div);
});
</script>"""


@pytest.mark.skipif(shutil.which("chromium") is None, reason="headless Chromium is not installed (Debian: chromium)")
def test_headless_chromium_loads_every_image_without_console_errors(report, tmp_path):
    # The report has no script of its own: a copy gets one that counts the images that did not load.
    page = tmp_path / "checked.html"
    page.write_text(report.read_text(encoding="utf-8").replace("<head>", "<head>" + CHECK, 1), encoding="utf-8")
    done = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                           "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000", "--dump-dom",
                           page.as_uri()], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert 'id="check">images=18 broken=0 errors=0<' in done.stdout, done.stdout[-500:]
    console = [line for line in done.stderr.splitlines() if "CONSOLE" in line and ("rror" in line or "Uncaught" in line)]
    assert console == []
