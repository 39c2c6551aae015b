#!/bin/sh
# Install the Debian packages the Python tests need beyond the venv, when missing:
# iproute2 (`ip`), with which tests/ros/test_two_hosts.py makes two network namespaces.
# A no-op when everything is there. Without root the namespaces cannot be made (that test is
# skipped, saying so), so nothing is installed then.
set -e
command -v ip >/dev/null 2>&1 && exit 0
if [ "$(id -u)" -ne 0 ]; then
    echo "test deps: iproute2 is missing and this is not root: the two-host test will be skipped" >&2
    exit 0
fi
echo "test deps: installing iproute2" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get install -y --no-install-recommends iproute2 >/dev/null 2>&1 || {
    apt-get update >/dev/null
    apt-get install -y --no-install-recommends iproute2
}
