"""The evaluation's report page opened in a real headless Chromium (Debian's package; .ci/run
installs it): every image and video loads, and a screenshot is not blank."""

import re
import shutil
import subprocess

import imageio.v3 as iio
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(*args: str) -> str:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True).stdout


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (apt install chromium; .ci/run installs it)")
def test_the_report_page_loads_in_a_browser(tmp_path):
    from agents.evaluate import main

    args = ["-c", "baseline", "-c", "tuned", "--speeds", "1.2", "--episodes", "1", "--settle", "1"]
    args += [
        "--duration",
        "2",
        "--no-extra",
        "--no-progress",
        "--out",
        str(tmp_path),
        "--video",
        "--video-seconds",
        "1",
    ]
    assert main(args) == 0
    page = tmp_path / "report.html"
    text = page.read_text()
    assert "python -m agents.evaluate -c baseline -c tuned" in text and "Seeds 1000000..1000000" in text
    assert "<table>" in text and "tuned cascade" in text
    dom = _chromium("--dump-dom", page.as_uri())
    m = re.search(r'<p id="load-status">images (\d+)/(\d+) videos (\d+)/(\d+)', dom)
    assert m, dom[-500:]
    images_ok, images, videos_ok, videos = map(int, m.groups())
    assert images >= 3 and images_ok == images  # the steady-state figures and the comparison
    assert videos == 3 and videos_ok == videos  # two controllers and the side by side
    shot = tmp_path / "shot.png"
    _chromium("--window-size=1000,1400", f"--screenshot={shot}", page.as_uri())
    pixels = iio.imread(shot)
    assert pixels.std() > 10.0  # tables and figures, not a blank page


def test_the_report_carries_the_step_and_creep_figures(tmp_path):
    from delfly_gym.evaluation.report import write_report

    notes = ["paper cascade, 0.2 m set-point steps at 1.2 m/s: x: rise 3.1 s <fast>", "creep +1.2 %/min"]
    text = write_report(tmp_path, [], "python -m agents.evaluate", notes=notes).read_text()
    assert "<h2>Step responses and throttle creep</h2>" in text
    assert "x: rise 3.1 s &lt;fast&gt;</li>" in text and "creep +1.2 %/min</li>" in text
    with pytest.raises(ValueError, match="notes"):
        write_report(tmp_path, [], "python -m agents.evaluate", notes="one line")
