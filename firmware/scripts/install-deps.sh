#!/bin/sh
# Install the Debian packages the firmware build and its simavr harness need.
# A no-op when everything is already there; installs only what is missing.
exec sh "$(dirname "$0")/../../scripts/install-debian-packages.sh" \
    gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev pkg-config
