"""The run report in a real browser: Debian's chromium, headless (``make test`` installs it).

The page is loaded over the DevTools protocol (``tests.report.browser``), so the test sees what
a user would: the plots decoded and laid out, their pixels in the screenshot, the headings in
the DOM, and every console error, uncaught exception or failed load.
"""
from pathlib import Path

import numpy as np
import pytest

from tests.report.browser import Browser, missing_chromium_message
from tests.report.synthetic_run import write_run
from worm_ros import report

#: What a plot's area must hold to count as drawn: this share of pixels off the page's white
#: and this many distinct colours (curves, bands, labels).
MIN_INK_SHARE = 0.05
MIN_COLOURS = 50
PLOTS = """[...document.querySelectorAll('img.plot')].map(img => {
    const box = img.getBoundingClientRect();
    return {id: img.id, decoded: img.complete && img.naturalWidth > 0,
            left: box.left + window.scrollX, top: box.top + window.scrollY,
            width: box.width, height: box.height};
})"""
HEADINGS = "[...document.querySelectorAll('h1, h2')].map(h => h.textContent)"


@pytest.fixture
def browser():
    """A fresh chromium per test (its helper processes end with the test)."""
    missing = missing_chromium_message()
    if missing:
        pytest.fail(missing, pytrace=False)
    with Browser() as chromium:
        yield chromium


@pytest.fixture(scope='module')
def shadow_run(tmp_path_factory) -> Path:
    """A run with all three plots: a board reading 5 % above its shadow twin."""
    run_dir = tmp_path_factory.mktemp('runs') / 'browser'
    write_run(run_dir, 2, backend='serial', measured_gain=1.05)
    report.write_report(run_dir)
    return run_dir


def drawn(screenshot: np.ndarray, area: dict) -> tuple[float, int]:
    """(share of non-white pixels, distinct colours) of ``area`` (CSS px = screen px)."""
    top, left = round(area['top']), round(area['left'])
    pixels = screenshot[top:top + round(area['height']), left:left + round(area['width'])]
    assert pixels.shape[0] > 100 and pixels.shape[1] > 500, f'{area["id"]}: laid out too small'
    ink = np.any(pixels < 0.95, axis=-1).mean()
    colours = len(np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0))
    return float(ink), colours


def test_the_report_renders_its_plots_and_titles_without_errors(browser, shadow_run):
    page = browser.open(shadow_run / 'report.html')
    assert page.errors == []
    assert page.evaluate(HEADINGS) == [
        'Run report: browser', 'Pressure, elongation and positions', 'Anchors', 'Cycles',
        'Measured against predicted', 'Settings', 'Node exit codes']
    assert page.evaluate("document.title") == 'Run report: browser'
    plots = page.evaluate(PLOTS)
    assert [p['id'] for p in plots] == ['report-crawl', 'report-anchors', 'report-shadow']
    for plot in plots:
        assert plot['decoded'], f'{plot["id"]}: the image did not decode'
        ink, colours = drawn(page.screenshot, plot)
        assert ink > MIN_INK_SHARE and colours > MIN_COLOURS, (plot['id'], ink, colours)
    cycle_rows = page.evaluate("document.querySelectorAll('#cycles + p + table tr').length")
    assert cycle_rows == 1 + 2 + 1  # header, two cycles, total


def test_a_partial_run_shows_its_banner_above_the_plots(browser, tmp_path):
    run_dir = tmp_path / 'partial'
    write_run(run_dir, 1)
    (run_dir / 'summary.json').unlink()
    report.write_report(run_dir)
    page = browser.open(run_dir / 'report.html')
    assert page.errors == []
    banner = page.evaluate("""(() => { const b = document.getElementById('banner');
        const box = b.getBoundingClientRect();
        return {text: b.textContent, top: box.top + window.scrollY, height: box.height}; })()""")
    assert 'summary.json: missing' in banner['text'] and banner['height'] > 20
    assert banner['top'] < page.evaluate(PLOTS)[0]['top']


def test_the_browser_check_sees_console_errors_exceptions_and_broken_images(browser, tmp_path):
    """The check itself: a page with each fault is caught, so a clean report means clean."""
    bad = tmp_path / 'bad.html'
    bad.write_text('<!DOCTYPE html><html><body><img class="plot" id="x" src="missing.png">'
                   '<script>console.error("boom"); null.x;</script></body></html>')
    page = browser.open(bad)
    assert any(e.startswith('console: boom') for e in page.errors)
    assert any(e.startswith('exception: TypeError') for e in page.errors)
    assert any('missing.png' in e for e in page.errors)
    assert page.evaluate(PLOTS)[0]['decoded'] is False
