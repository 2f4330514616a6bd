"""fps-report writes one self-contained HTML page; a real headless browser (Debian's chromium)
renders it and every image decodes (naturalWidth > 0). Skips, with the reason, where no browser
is installed; fails instead under CI=true (conftest.require_tool)."""

import os
import re
import shutil
import subprocess

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rclpy")

from conftest import require_tool  # noqa: E402
from fps_coords.plot.cli import report_main  # noqa: E402
from fps_coords.plot.synth import write_synthetic_night  # noqa: E402

BROWSER = next((shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)


@pytest.fixture
def browser():
    require_tool(BROWSER is not None, "a headless browser (chromium, chromium-browser or google-chrome)",
                 "apt-get install chromium (as .ci/run does)")
    return BROWSER

# Written into the DOM before --dump-dom: per image its id, load state and natural size.
PROBE = """<script>
window.addEventListener('load', function () {
  var out = [];
  document.querySelectorAll('img').forEach(function (i) {
    out.push(i.id + ':' + (i.complete ? 'complete' : 'pending') + ':' + i.naturalWidth + 'x' + i.naturalHeight);
  });
  var p = document.createElement('pre'); p.id = 'probe'; p.textContent = out.join(' ');
  document.body.appendChild(p);
});
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    log = d / "night.mcap"
    write_synthetic_night(log, hours=0.4, rate_hz=0.05, n_fields=2, unreachable=(3,))
    assert report_main([str(log)]) == 0
    return d / "night.html"


def test_self_contained(report):
    text = report.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert "<table id='summary'>" in text and text.count("<tr>") == 1 + 3  # header, 2 fields, overall
    srcs = re.findall(r"src='([^']*)'", text)
    assert len(srcs) == 1 + 2 * 2  # night, and per field wok + night
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"(href|src)=['\"](https?:|//)", text)  # nothing fetched from a network
    assert "<script" not in text


def _chromium(args, tmp_path, timeout=120):
    cmd = [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={tmp_path / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=dict(os.environ, HOME=str(tmp_path)))


def test_renders_in_headless_chromium(browser, report, tmp_path):
    probed = tmp_path / "probed.html"
    probed.write_text(report.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"), encoding="utf-8")
    r = _chromium(["--virtual-time-budget=10000", "--dump-dom", probed.as_uri()], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    m = re.search(r"<pre id=\"probe\">([^<]*)</pre>", r.stdout)
    assert m, f"probe not in the dumped DOM: {r.stdout[:500]} {r.stderr[-1000:]}"
    images = m.group(1).split()
    assert len(images) == 5
    for item in images:
        gid, state, size = item.split(":")
        w, h = (int(v) for v in size.split("x"))
        assert state == "complete" and w > 300 and h > 300, item
    assert "Summary" in r.stdout and "<table id=\"summary\">" in r.stdout


def test_screenshot_is_not_blank(browser, report, tmp_path):
    shot = tmp_path / "shot.png"
    r = _chromium([f"--screenshot={shot}", "--window-size=1200,2400", "--virtual-time-budget=10000",
                   report.as_uri()], tmp_path)
    assert r.returncode == 0 and shot.exists(), r.stderr[-2000:]
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(shot)
    assert img.shape[0] >= 2000 and img.shape[1] >= 1000
    # not a blank page: many distinct colours, and plenty of non-white pixels
    rgb = (img[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    assert len(np.unique(rgb, axis=0)) > 50
    assert (rgb.min(1) < 200).mean() > 0.05
