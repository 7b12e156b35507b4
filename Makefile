# ddmr_twin developer entry points (see README.md).
#
#   make demo          build .venv if needed, run the main job on the built-in robot
#   make test          build .venv if needed, lint-imports (the layers), pytest over test/ (netns)
#   make bench         build .venv if needed, run every bench/bench_*.py
#   make colcon-test   colcon build + colcon test of this package in a temporary workspace
#   make venv          only build .venv (PyPI ROS 2 Jazzy wheels + requirements.txt)
#   make clean-venv    remove .venv
#
# Variables that can be overridden on the command line:
#   PYTHON=python3  ROS_DOMAIN_ID=57  VENV=.venv  DEMO_ARGS=...  PYTEST_ARGS=...
#   COLCON_WS=<dir> (keep the colcon workspace there instead of a removed temporary one)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

PYTHON ?= python3
VENV ?= .venv
VENV_DIR := $(abspath $(VENV))
VENV_BIN := $(VENV_DIR)/bin
VENV_PY := $(VENV_BIN)/python
CACHE_DIR := $(CURDIR)/.cache

# Every recipe below runs with this environment; rclpy needs all of it.
# - Keep DDS discovery on this machine, on a domain of its own (override ROS_DOMAIN_ID=N).
# - The PyPI ROS wheels put the ament index and the .msg files under $(VENV)/share, so the
#   venv is an ament prefix (rclpy looks up its RMW implementation there).
ROS_DOMAIN_ID ?= 57
export ROS_DOMAIN_ID
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(VENV_DIR)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export ROS_LOG_DIR ?= $(CACHE_DIR)/ros_log
export NUMBA_CACHE_DIR ?= $(CACHE_DIR)/numba
export MPLCONFIGDIR ?= $(CACHE_DIR)/matplotlib

DEPS_STAMP := $(VENV_DIR)/.ddmr_twin-deps.stamp
PKG_STAMP := $(VENV_DIR)/.ddmr_twin-pkg.stamp
COMPILE_STAMP := $(NUMBA_CACHE_DIR)/.ddmr_twin-compiled.stamp
# the sources of the compiled kernels (numba keys its cache by their content)
KERNEL_SOURCES := $(wildcard ddmr_twin/model/*.py) ddmr_twin/drive/sim.py \
  ddmr_twin/control/wheel_controller.py ddmr_twin/precompile.py

.PHONY: help venv cache-dirs demo test bench colcon-test clean-venv

help:
	@sed -n '3,9p' $(firstword $(MAKEFILE_LIST)) | sed 's/^# \{0,1\}//'

venv: $(COMPILE_STAMP)

# Third-party packages: redone when a requirements file changes.
$(DEPS_STAMP): requirements.txt requirements-noros.txt
	test -x $(VENV_PY) || $(PYTHON) -m venv $(VENV_DIR)
	$(VENV_PY) -m pip install -q --upgrade pip
	$(VENV_PY) -m pip install -q -r requirements.txt
	touch $@

# ddmr_twin itself, editable. An editable install leaves out setup.py's data_files, so
# the ament index entry and share/ddmr_twin (package.xml, config/, launch/) are linked
# into the venv by hand, the way `colcon build --symlink-install` would: ament index
# look-ups in the venv then see the working tree's files.
SHARE_DIR := $(VENV_DIR)/share/ddmr_twin
INDEX_DIR := $(VENV_DIR)/share/ament_index/resource_index/packages
$(PKG_STAMP): $(DEPS_STAMP) setup.py setup.cfg package.xml resource/ddmr_twin Makefile
	$(VENV_PY) -m pip install -q --no-deps -e .
	mkdir -p $(SHARE_DIR) $(INDEX_DIR)
	ln -sfn $(CURDIR)/resource/ddmr_twin $(INDEX_DIR)/ddmr_twin
	ln -sfn $(CURDIR)/package.xml $(SHARE_DIR)/package.xml
	ln -sfn $(CURDIR)/config $(SHARE_DIR)/config
	ln -sfn $(CURDIR)/launch $(SHARE_DIR)/launch
	touch $@

# The install's set-up step: compile the model kernels into the cache the targets use
# (NUMBA_CACHE_DIR), so that no test, demo or benchmark waits for numba; redone when a
# kernel source changes.
$(COMPILE_STAMP): $(PKG_STAMP) $(KERNEL_SOURCES)
	mkdir -p $(NUMBA_CACHE_DIR)
	$(VENV_PY) -m ddmr_twin compile
	touch $@

cache-dirs:
	@mkdir -p $(NUMBA_CACHE_DIR) $(ROS_LOG_DIR) $(MPLCONFIGDIR)

# The main job. The lead finalizes the command; DEMO_ARGS passes extra arguments.
demo: $(COMPILE_STAMP) | cache-dirs
	$(VENV_PY) -m ddmr_twin demo $(DEMO_ARGS)

# The tests run in a private network namespace with only loopback (tools/in-private-netns,
# as root): python-can's udp_multicast bus and DDS discovery cannot leave the machine.
NETNS := $(CURDIR)/tools/in-private-netns

# lint-imports first: the layers of docs/ARCHITECTURE.md (.importlinter) in a second
test: $(COMPILE_STAMP) | cache-dirs
	$(VENV_BIN)/lint-imports --no-logo --cache-dir $(CACHE_DIR)/import_linter
	$(NETNS) $(VENV_PY) -m pytest -q test/ $(PYTEST_ARGS)

bench: $(COMPILE_STAMP) | cache-dirs
	shopt -s nullglob; scripts=(bench/bench_*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo 'no bench/bench_*.py scripts'; fi; \
	for script in "$${scripts[@]}"; do \
	  echo "== $$script"; \
	  $(VENV_PY) "$$script"; \
	done

# colcon from the venv builds and tests the package as a ROS 2 workspace would: the package
# is symlinked into <ws>/src, built (plain install, no --symlink-install) and tested with
# colcon's pytest step. colcon sources the package's install hooks for the tests, which put
# <ws>/install/ddmr_twin first on AMENT_PREFIX_PATH and PYTHONPATH.
colcon-test: $(COMPILE_STAMP) | cache-dirs
	ws='$(COLCON_WS)'; \
	if [ -z "$$ws" ]; then ws=$$(mktemp -d -t ddmr_twin_ws.XXXXXX); trap 'rm -rf "$$ws"' EXIT; fi; \
	mkdir -p "$$ws/src"; \
	if [ -L "$$ws/src/ddmr_twin" ] || [ ! -e "$$ws/src/ddmr_twin" ]; then \
	  ln -sfn '$(CURDIR)' "$$ws/src/ddmr_twin"; \
	fi; \
	cd "$$ws"; \
	export PATH='$(VENV_BIN)':"$$PATH" VIRTUAL_ENV='$(VENV_DIR)'; \
	colcon build --base-paths src --event-handlers console_cohesion+; \
	site=$$(echo "$$ws"/install/ddmr_twin/lib/python3*/site-packages); \
	PYTHONPATH="$$site$${PYTHONPATH:+:$$PYTHONPATH}" '$(VENV_PY)' -m ddmr_twin compile; \
	rc=0; \
	'$(NETNS)' colcon test --base-paths src --return-code-on-test-failure \
	  --event-handlers console_direct+ || rc=$$?; \
	colcon test-result --verbose || [ $$rc -ne 0 ] || rc=1; \
	exit $$rc

clean-venv:
	rm -rf $(VENV_DIR)
