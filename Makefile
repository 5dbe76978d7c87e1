# gpi_ros: build, test and run everything from a local virtualenv (.venv) with the
# ROS 2 Kilted PyPI wheels. No system ROS and nothing to source: the wheels' .pth file
# sets LD_LIBRARY_PATH and ours sets AMENT_PREFIX_PATH for every python of .venv.
#
#   make bootstrap   venv + pinned deps, interface package, editable gpi_ros (stamped)
#   make test        run the test suite
#   make help        list all targets

PYTHON ?= python3
VENV := .venv
CMAKE ?= cmake
JOBS ?= 2
PIP_FLAGS ?= -q
PYTEST_ARGS ?=
DEMO_ARGS ?=
BENCH_ARGS ?=

# Loopback-only DDS discovery for every recipe (Kilted's default is the whole subnet).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# Fast DDS profile (user data over UDP loopback, see the file) unless one is set already.
export FASTDDS_DEFAULT_PROFILES_FILE ?= $(CURDIR)/config/fastdds_profile.xml

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

VENV_ABS := $(abspath $(VENV))
VPY := $(VENV)/bin/python
BUILD := build
IFACE_SRC := msg_defs
IFACE_BUILD := $(BUILD)/msg_defs
IFACE_FILES := $(IFACE_SRC)/CMakeLists.txt $(IFACE_SRC)/package.xml \
	$(wildcard $(IFACE_SRC)/msg/*.msg $(IFACE_SRC)/srv/*.srv)

# A ROS_DOMAIN_ID per run (100..199 from the shell's PID) unless one is already set,
# so concurrent runs never see each other. Used as a prefix of the recipe lines.
WITH_DOMAIN_ID = export ROS_DOMAIN_ID="$${ROS_DOMAIN_ID:-$$(( $$$$ % 100 + 100 ))}"; \
	echo "ROS_DOMAIN_ID=$$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$$ROS_AUTOMATIC_DISCOVERY_RANGE";

# Adds the venv to AMENT_PREFIX_PATH (ament_index lookups: message definitions, package share
# dirs, ros2 run) at the start of every python of the venv, after an existing value: a sourced
# overlay (a colcon install/setup.bash) comes first, as in a ROS install.
define AMENT_PTH
import os, sys; _p = [x for x in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if x]; os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(_p if sys.prefix in _p else _p + [sys.prefix])
endef
export AMENT_PTH

.PHONY: help bootstrap deps interfaces package nftables test demo bench clean

help:
	@echo "gpi_ros targets:"
	@echo "  make bootstrap   create $(VENV), install pinned deps, build the interfaces, install gpi_ros (-e)"
	@echo "  make interfaces  (re)build and install the gpi_ros_interfaces package (msg_defs/) into $(VENV)"
	@echo "  make test        bootstrap, then run the tests (PYTEST_ARGS='...' for extra pytest args)"
	@echo "  make nftables    install nft (apt-get, as root) for the emulated-hosts tests and bench/hosts.py"
	@echo "  make demo        bootstrap, then run '$(VENV)/bin/gpi-ros demo \$$(DEMO_ARGS)'"
	@echo "  make bench       bootstrap, then run every bench/*.py (BENCH_ARGS='...')"
	@echo "  make clean       remove $(BUILD)/ and $(VENV)/"
	@echo "Variables: PYTHON=$(PYTHON) JOBS=$(JOBS); ROS_DOMAIN_ID is chosen per run unless set."
	@echo "Every recipe runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST."

bootstrap: $(VENV)/.deps $(VENV)/.interfaces $(VENV)/.package
deps: $(VENV)/.deps
interfaces: $(VENV)/.interfaces
package: $(VENV)/.package

# 1. The venv with every pinned runtime, test and build dependency.
$(VENV)/.deps: requirements.txt requirements-build.txt
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || \
	  { echo "$(PYTHON) is not CPython 3.11: the ROS 2 Kilted PyPI wheels are cp311 only (make PYTHON=python3.11)"; exit 1; }
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install $(PIP_FLAGS) -r requirements.txt -r requirements-build.txt
	touch $@

# 2. The interface package, built with plain cmake and installed into the venv prefix
#    (Python module in site-packages, libraries in lib/, .msg/.srv in share/).
$(VENV)/.interfaces: $(VENV)/.deps $(IFACE_FILES)
	@command -v $(CMAKE) >/dev/null || { echo "$(CMAKE) not found (apt-get install cmake g++)"; exit 1; }
	@# A cache from another checkout or venv location cannot be reused.
	grep -qsx 'CMAKE_HOME_DIRECTORY:INTERNAL=$(CURDIR)/$(IFACE_SRC)' $(IFACE_BUILD)/CMakeCache.txt \
	  && grep -qsx 'CMAKE_INSTALL_PREFIX:PATH=$(VENV_ABS)' $(IFACE_BUILD)/CMakeCache.txt \
	  || rm -rf $(IFACE_BUILD)
	export AMENT_PREFIX_PATH=$(VENV_ABS) CMAKE_PREFIX_PATH=$(VENV_ABS); unset MAKELEVEL; \
	$(CMAKE) -S $(IFACE_SRC) -B $(IFACE_BUILD) \
	  -DCMAKE_INSTALL_PREFIX=$(VENV_ABS) -DBUILD_TESTING=OFF \
	  -DPython3_EXECUTABLE=$(VENV_ABS)/bin/python -DCMAKE_BUILD_TYPE=Release; \
	$(CMAKE) --build $(IFACE_BUILD) -j$(JOBS); \
	$(CMAKE) --install $(IFACE_BUILD) > $(IFACE_BUILD)/install.log
	env -u AMENT_PREFIX_PATH -u PYTHONPATH -u LD_LIBRARY_PATH -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
	  $(VPY) -c 'import rclpy, gpi_ros_interfaces.msg, gpi_ros_interfaces.srv'
	touch $@

# 3. gpi_ros itself, editable. --use-pep517: see requirements-build.txt (setuptools).
#    Editable wheels skip setup.py's data_files and put the console scripts in .venv/bin, so the
#    venv is made an install space by hand, as colcon build --symlink-install would: real
#    share/gpi_ros directories with one link per file (ros2 launch walks share/ with os.walk,
#    which does not enter linked directories) and lib/gpi_ros/<executable> links to the
#    console scripts (where ros2 run and ros2 pkg executables look).
SHARE_FILES := package.xml $(wildcard config/*.yaml config/*.xml config/suite/*.yaml launch/*.launch.py)

$(VENV)/.package: $(VENV)/.deps setup.py setup.cfg Makefile $(SHARE_FILES)
	$(VPY) -m pip install $(PIP_FLAGS) --no-deps --no-build-isolation --use-pep517 -e .
	site=$$($(VPY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'); \
	printf '%s\n' "$$AMENT_PTH" > "$$site/gpi_ros_ament_prefix_path.pth"
	mkdir -p $(VENV)/share/ament_index/resource_index/packages
	cp resource/gpi_ros $(VENV)/share/ament_index/resource_index/packages/gpi_ros
	rm -rf $(VENV)/share/gpi_ros $(VENV)/lib/gpi_ros
	for f in $(SHARE_FILES); do mkdir -p $(VENV)/share/gpi_ros/$$(dirname $$f); \
	  ln -s $(CURDIR)/$$f $(VENV)/share/gpi_ros/$$f; done
	mkdir -p $(VENV)/lib/gpi_ros
	for exe in $$($(VPY) -c 'from importlib.metadata import distribution as d; \
	  print(*(e.name for e in d("gpi_ros").entry_points if e.group == "console_scripts"))'); do \
	  ln -s ../../bin/$$exe $(VENV)/lib/gpi_ros/$$exe; done
	touch $@

# nft (nftables) for the emulated-hosts tests (test/test_ros_network.py) and bench/hosts.py: installed
# with apt-get when missing and root; otherwise those tests are skipped and say why.
nftables:
	@if command -v nft >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing nftables (nft) for the emulated-hosts tests"; \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q nftables >/dev/null \
	  || { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q nftables >/dev/null; } \
	  || echo "warning: apt-get install nftables failed: the emulated-hosts tests will be skipped"; \
	else echo "note: nft is not installed and this is not a root apt machine: the emulated-hosts tests will be skipped"; fi

test: bootstrap nftables
	@$(WITH_DOMAIN_ID) set -x; $(VPY) -m pytest -q --durations=25 test $(PYTEST_ARGS)

demo: bootstrap
	@$(WITH_DOMAIN_ID) set -x; $(VENV)/bin/gpi-ros demo $(DEMO_ARGS)

bench: bootstrap nftables
	@$(WITH_DOMAIN_ID) \
	for f in bench/*.py; do \
	  [ -e "$$f" ] || continue; \
	  echo "+ $(VPY) $$f $(BENCH_ARGS)"; \
	  $(VPY) "$$f" $(BENCH_ARGS); \
	done

clean:
	rm -rf $(BUILD) $(VENV)
