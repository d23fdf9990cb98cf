"""The leaderboard page in a real headless browser (Debian's Chromium): every plot is
there, parsed as SVG, and draws something. Skipped with the reason where no Chromium is
installed; CI installs it (scripts/setup.sh) and sets TFP_REQUIRE_BROWSER=1, which turns
the skip into a failure."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tfp_bench.board.leaderboard import DEFAULT_DIR, render_html

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars"]


@pytest.fixture(scope="module")
def chromium():
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("TFP_REQUIRE_BROWSER") == "1":
            pytest.fail("TFP_REQUIRE_BROWSER=1 but no chromium on PATH (scripts/setup.sh installs Debian's as root)")
        pytest.skip("no chromium on PATH: apt-get install chromium (scripts/setup.sh does, as root)")
    return path


def _run(chromium: str, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([chromium, *FLAGS, f"--user-data-dir={tmp / 'profile'}", *args], capture_output=True,
                          text=True, timeout=120, check=True)


def _screenshot(chromium: str, tmp: Path, page: Path, name: str) -> np.ndarray:
    from PIL import Image

    shot = tmp / f"{name}.png"
    _run(chromium, tmp, "--window-size=900,900", f"--screenshot={shot}", page.as_uri())
    return np.asarray(Image.open(shot).convert("RGB")).astype(int)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("page")
    path = tmp / "index.html"
    path.write_text(render_html(DEFAULT_DIR))
    return path


def test_the_browser_parses_every_plot_as_svg(chromium, page, tmp_path):
    dom = _run(chromium, tmp_path, "--dump-dom", page.as_uri()).stdout
    figures = re.findall(r"<figure class=\"plot\" id=\"(plot-\d+)\" data-kind=\"(\w+)\">(.*?)</figure>", dom, re.S)
    kinds = {k for _, k, _ in figures}
    want = {"success", "dt"} | ({"gains"} if list((DEFAULT_DIR / "analyses").glob("**/gains.json")) else set())
    assert kinds == want, kinds
    for ident, _, body in figures:
        assert body.startswith("<svg"), ident
        assert len(re.findall(r"<path", body)) >= 5, ident  # axes, ticks, bars or lines drawn


@pytest.mark.parametrize("kind", ["success", "dt", "gains"])
def test_each_kind_of_plot_draws_something(chromium, page, kind, tmp_path):
    html = page.read_text()
    ids = re.findall(rf"<figure class='plot' id='(plot-\d+)' data-kind='{kind}'>", html)
    if not ids:
        assert kind == "gains" and not list((DEFAULT_DIR / "analyses").glob("**/gains.json"))
        pytest.skip("no committed gain analysis to plot")
    only = tmp_path / f"{kind}.html"
    # the page with everything but this one plot hidden (CSS only: the page has no script)
    only.write_text(html.replace("</head>", f"<style>body>*:not(#{ids[0]}){{display:none}}</style></head>", 1))
    img = _screenshot(chromium, tmp_path, only, kind)
    ink = (img < 235).any(axis=2)
    assert ink.mean() > 0.01, f"{kind} plot looks blank ({ink.mean():.4f} of the pixels drawn)"
    colours = {tuple(c) for c in img[ink][:: max(1, ink.sum() // 5000)] // 32}
    assert len(colours) >= 3, f"{kind} plot has {len(colours)} colours"
    blank = tmp_path / "blank.html"
    blank.write_text(html.replace("</head>", "<style>body>*{display:none}</style></head>", 1))
    assert (_screenshot(chromium, tmp_path, blank, "blank") < 235).any(axis=2).mean() < 0.001  # the check can fail
