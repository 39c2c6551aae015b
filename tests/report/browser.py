"""Debian's chromium, headless, driven over the DevTools protocol on a pipe (no dependency).

``--remote-debugging-pipe`` makes chromium read protocol commands on its fd 3 and write replies
and events on its fd 4, each a JSON message ended by a NUL byte. ``Browser.open`` loads a page
and returns what a test checks: the page's errors (console errors, uncaught exceptions, failed
loads: the protocol's ``Runtime`` and ``Log`` events), a full-page screenshot, and values the
page computes (``evaluate``).
"""
from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np

from tests import children

CHROMIUM = '/usr/bin/chromium'
#: s the browser's helper processes (renderers, zygote) may take to exit after it.
EXIT_GRACE_S = 5.0
#: Flags for a headless chromium run as root, offline, with nothing but the page.
FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--hide-scrollbars', '--remote-debugging-pipe')
TIMEOUT_S = 60.0


class BrowserError(RuntimeError):
    """Chromium did not answer as the protocol says; the message holds its log."""


def missing_chromium_message() -> str | None:
    """Why the browser cannot run, or None when it can."""
    if os.access(CHROMIUM, os.X_OK):
        return None
    return (f'{CHROMIUM} is missing: `make test` installs Debian\'s chromium '
            '(scripts/install-debian-packages.sh chromium; or apt-get install chromium)')


@dataclass
class Page:
    """A loaded page: its errors, its full-page screenshot (RGB, 0..1) and the browser."""

    errors: list[str]
    screenshot: np.ndarray
    session: str
    browser: Browser = field(repr=False)

    def evaluate(self, expression: str):
        """The JSON value of a JavaScript expression in the page."""
        reply = self.browser.call('Runtime.evaluate', {'expression': expression,
                                                       'returnByValue': True}, self.session)
        if 'exceptionDetails' in reply:
            raise BrowserError(f'{expression}: {reply["exceptionDetails"]}')
        return reply['result'].get('value')


class Browser:
    """One headless chromium with a fresh profile, in a process group of its own; ``close()``
    (or leaving its ``with`` block) ends it and every helper process it started."""

    def __init__(self, width_px: int = 1200, height_px: int = 900) -> None:
        self._size = (width_px, height_px)
        self._profile = tempfile.mkdtemp(prefix='worm-chromium-')
        self._log = open(Path(self._profile) / 'chromium.log', 'w+b')
        to_chromium, self._commands = os.pipe()
        self._replies, from_chromium = os.pipe()

        def pipes_on_3_and_4() -> None:
            os.dup2(to_chromium, 3)
            os.dup2(from_chromium, 4)

        self._process = subprocess.Popen(
            [CHROMIUM, *FLAGS, f'--user-data-dir={self._profile}', 'about:blank'],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
            preexec_fn=pipes_on_3_and_4, close_fds=False, start_new_session=True)
        os.close(to_chromium)
        os.close(from_chromium)
        self._next_id = 0
        self._buffer = b''
        self._events: list[dict] = []

    def _log_tail(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors='replace')[-3000:]

    def _receive(self, deadline: float) -> dict:
        while b'\0' not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._replies], [], [], left)[0]:
                raise BrowserError(f'chromium did not answer in time; its log:\n'
                                   f'{self._log_tail()}')
            chunk = os.read(self._replies, 1 << 20)
            if not chunk:
                raise BrowserError(f'chromium closed the pipe; its log:\n{self._log_tail()}')
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b'\0', 1)
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        """Send a command and return its result; events that come first are kept."""
        self._next_id += 1
        command = {'id': self._next_id, 'method': method, 'params': params or {}}
        if session:
            command['sessionId'] = session
        os.write(self._commands, json.dumps(command).encode() + b'\0')
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            message = self._receive(deadline)
            if message.get('id') == self._next_id:
                if 'error' in message:
                    raise BrowserError(f'{method}: {message["error"]}')
                return message['result']
            self._events.append(message)

    def _wait_for(self, method: str, session: str) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while not any(e.get('method') == method and e.get('sessionId') == session
                      for e in self._events):
            self._events.append(self._receive(deadline))

    def open(self, path: Path) -> Page:
        """Load ``path`` in a new tab; return the page once loaded, with its screenshot."""
        target = self.call('Target.createTarget', {'url': 'about:blank'})['targetId']
        session = self.call('Target.attachToTarget', {'targetId': target,
                                                      'flatten': True})['sessionId']
        for domain in ('Page', 'Runtime', 'Log'):
            self.call(f'{domain}.enable', {}, session)
        width, height = self._size
        self.call('Emulation.setDeviceMetricsOverride',
                  {'width': width, 'height': height, 'deviceScaleFactor': 1, 'mobile': False},
                  session)
        self._events.clear()
        self.call('Page.navigate', {'url': path.resolve().as_uri()}, session)
        self._wait_for('Page.loadEventFired', session)
        size = self.call('Page.getLayoutMetrics', {}, session)['cssContentSize']
        shot = self.call('Page.captureScreenshot', {
            'format': 'png', 'captureBeyondViewport': True,
            'clip': {'x': 0, 'y': 0, 'width': size['width'], 'height': size['height'],
                     'scale': 1}}, session)
        import base64

        from matplotlib.image import imread
        pixels = imread(BytesIO(base64.b64decode(shot['data'])), format='png')[..., :3]
        return Page(page_errors([e for e in self._events if e.get('sessionId') == session]),
                    pixels, session, self)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *_) -> None:
        self.close()

    def close(self) -> None:
        try:
            helpers = children.live_descendants(self._process.pid)
            if self._process.poll() is None:
                try:
                    self.call('Browser.close')
                except (BrowserError, OSError):
                    pass
                try:
                    self._process.wait(timeout=EXIT_GRACE_S)
                except subprocess.TimeoutExpired:
                    self._process.kill()
                    self._process.wait()
            if children.wait_gone(helpers, EXIT_GRACE_S):
                try:
                    os.killpg(self._process.pid, signal.SIGKILL)  # this browser's group only
                except ProcessLookupError:
                    pass
                children.wait_gone(helpers, EXIT_GRACE_S)
        finally:
            os.close(self._commands)
            os.close(self._replies)
            self._log.close()
            shutil.rmtree(self._profile, ignore_errors=True)


def page_errors(events: list[dict]) -> list[str]:
    """The errors among a page's protocol events: console errors and assertions, uncaught
    exceptions, and error log entries (failed loads, blocked content)."""
    errors = []
    for event in events:
        method, params = event.get('method'), event.get('params', {})
        if method == 'Runtime.consoleAPICalled' and params.get('type') in ('error', 'assert'):
            errors.append('console: ' + ' '.join(str(a.get('value', a.get('description')))
                                                 for a in params.get('args', [])))
        elif method == 'Runtime.exceptionThrown':
            details = params.get('exceptionDetails', {})
            errors.append('exception: ' + str(details.get('exception', {}).get(
                'description', details.get('text'))))
        elif method == 'Log.entryAdded' and params.get('entry', {}).get('level') == 'error':
            entry = params['entry']
            errors.append(f'log: {entry.get("text")} {entry.get("url", "")}'.strip())
    return errors
