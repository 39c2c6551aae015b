#!/bin/sh
# Install Debian's chromium, which the browser test of the run report drives headless
# (tests/report/test_report_browser.py). A no-op when it is already installed.
set -e
PKG=chromium
dpkg-query -W -f='${Status}' "$PKG" 2>/dev/null | grep -q "install ok installed" && exit 0
echo "test deps: installing $PKG" >&2
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get install -y --no-install-recommends $PKG >/dev/null 2>&1 || {
    $SUDO apt-get update >/dev/null
    $SUDO apt-get install -y --no-install-recommends $PKG
}
