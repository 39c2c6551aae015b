#!/bin/sh
# Usage: sh scripts/install-debian-packages.sh WHAT PACKAGE...
# Install the Debian PACKAGEs (needed for WHAT, named in the message) that are missing.
# A no-op when everything is already there; installs only what is missing.
set -e
what="$1"
shift
missing=""
for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
echo "$what: installing$missing" >&2
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get install -y --no-install-recommends $missing >/dev/null 2>&1 || {
    $SUDO apt-get update >/dev/null
    $SUDO apt-get install -y --no-install-recommends $missing
}
