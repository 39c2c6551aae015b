# Two set-up commands: `make demo` and `make test`. Each builds what is missing, and only that:
# a second run with nothing changed downloads and rebuilds nothing (every step is a file target).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BUILD := build
CYCLES ?= 5
PRESSURE_KPA ?= 3.0
PYTEST_ARGS ?=

MSG_SOURCES := $(shell find msg_defs -type f)
PROJECT_SOURCES := setup.py setup.cfg package.xml
REQUIREMENTS := requirements/runtime.txt requirements/build.txt requirements/test.txt
LOCK := requirements/lock.txt
UV_VERSION := 0.13.14

.PHONY: env demo test firmware clean lock
.DELETE_ON_ERROR:

env: $(VENV)/.project-installed

$(PY):
	python312=$$(scripts/find-python312) && "$$python312" -m venv $(VENV)

# Runtime, build and test requirements, exactly as locked (every package, transitive ones too,
# with its version and hashes); the ROS wheels' CMake exports are repointed right after.
$(VENV)/.requirements-installed: $(LOCK) | $(PY)
	$(PY) -m pip install --disable-pip-version-check -q --require-hashes -r $(LOCK)
	$(PY) scripts/fix-ros-cmake-exports.py $(VENV)
	touch $@

# Refresh $(LOCK) from the ranges in $(REQUIREMENTS) (the newest versions the package index
# serves now, for CPython 3.12 on x86_64 Linux, glibc >= 2.28), with uv in a venv of its own.
# Commit the result once `make test` passes with it.
lock: | $(PY)
	python312=$$(scripts/find-python312) && "$$python312" -m venv $(BUILD)/lock-tools
	$(BUILD)/lock-tools/bin/python -m pip install --disable-pip-version-check -q uv==$(UV_VERSION)
	$(BUILD)/lock-tools/bin/uv pip compile --quiet --generate-hashes --python-version 3.12 \
	  --python-platform x86_64-manylinux_2_28 --custom-compile-command 'make lock' \
	  $(REQUIREMENTS) -o $(LOCK)

# worm_msgs, built with ament_cmake + rosidl and installed into the venv prefix.
$(VENV)/.worm-msgs-installed: $(MSG_SOURCES) $(VENV)/.requirements-installed
	mkdir -p $(BUILD)
	cmake -S msg_defs -B $(BUILD)/msg_defs -DCMAKE_INSTALL_PREFIX=$(abspath $(VENV)) \
	  -DCMAKE_PREFIX_PATH=$(abspath $(VENV)) -DPython3_EXECUTABLE=$(abspath $(PY)) \
	  -DBUILD_TESTING=OFF > $(BUILD)/msg_defs-configure.log 2>&1 \
	  || { cat $(BUILD)/msg_defs-configure.log; exit 1; }
	cmake --build $(BUILD)/msg_defs -j2 > $(BUILD)/msg_defs-build.log 2>&1 \
	  || { tail -50 $(BUILD)/msg_defs-build.log; exit 1; }
	cmake --install $(BUILD)/msg_defs > $(BUILD)/msg_defs-install.log 2>&1 \
	  || { cat $(BUILD)/msg_defs-install.log; exit 1; }
	$(PY) -c "import worm_msgs.msg, worm_msgs.action"
	touch $@

# This project, editable, so source edits need no reinstall.
$(VENV)/.project-installed: $(PROJECT_SOURCES) $(VENV)/.worm-msgs-installed
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation --config-settings editable_mode=compat -e .
	touch $@

demo: env
	$(VENV)/bin/worm_bringup --cycles $(CYCLES) --pressure-kpa $(PRESSURE_KPA) --real-time-factor 2

# The pump-driver firmware for the board (installs gcc-avr and friends when missing).
firmware:
	$(MAKE) -C firmware hex

# Debian packages the Python tests need (iproute2, for the two-host test's namespaces).
$(BUILD)/.test-deps-installed: scripts/install-test-deps.sh
	sh scripts/install-test-deps.sh
	@mkdir -p $(BUILD) && if command -v ip >/dev/null; then touch $@; fi

# C unit tests of the firmware and the builds the serial tests use (emulator, .hex, simavr
# harness), then every Python test.
test: env $(BUILD)/.test-deps-installed
	$(MAKE) -C firmware test
	$(PY) -m pytest --durations=25 $(PYTEST_ARGS)

clean:
	$(MAKE) -C firmware clean
	rm -rf $(BUILD) $(VENV) runs results
