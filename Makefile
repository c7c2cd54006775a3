# lidarmap: the two commands are `make demo` and `make test`. Both set everything up on a
# fresh machine: Debian packages (installed with apt-get when run as root, otherwise the
# exact command is printed), a virtual environment in .venv, and the package itself.

PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
JOBS   ?= 2
OUT    ?= out/demo
APT_PACKAGES := build-essential cmake libeigen3-dev libnanoflann-dev libgtest-dev libusb-1.0-0
FIRMWARE_APT_PACKAGES := gcc-avr avr-libc arduino-core-avr

.PHONY: all demo test test-cpp test-python test-asan bench firmware fuzz setup deps clean

all: test

# ---------------------------------------------------------------- set-up
define ensure_apt
	@if command -v dpkg >/dev/null 2>&1; then \
	  missing=""; for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	  if [ -n "$$missing" ]; then \
	    if [ "$$(id -u)" = 0 ]; then \
	      echo "Installing Debian packages:$$missing"; \
	      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	    else \
	      echo "Missing Debian packages:$$missing"; echo "Run:  sudo apt-get install -y$$missing"; exit 1; \
	    fi; \
	  fi; \
	else \
	  echo "Not a Debian system: make sure Eigen 3, nanoflann and GoogleTest are installed."; \
	fi
endef

deps:
	$(call ensure_apt,$(APT_PACKAGES))

$(VENV)/.tools: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12"
	@touch $@

# The editable install rebuilds the extension incrementally in build/ when sources change.
setup: deps $(VENV)/.tools
	$(VPY) -m pip install -q --no-build-isolation -e ".[test,bench]"

# ---------------------------------------------------------------- the two commands
demo: setup
	$(VENV)/bin/lidarmap demo --out $(OUT) --no-window

test: setup test-cpp test-python

test-cpp: deps
	cmake -S . -B build/cpp -DLIDARMAP_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release
	cmake --build build/cpp -j $(JOBS)
	ctest --test-dir build/cpp --output-on-failure -j $(JOBS)

test-python: setup
	$(VPY) -m pytest -q

# C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer.
test-asan: deps
	cmake -S . -B build/asan -DLIDARMAP_BUILD_TESTS=ON -DLIDARMAP_SANITIZE=ON -DCMAKE_BUILD_TYPE=Debug
	cmake --build build/asan -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --test-dir build/asan --output-on-failure -j $(JOBS)

# ---------------------------------------------------------------- extras
bench: setup
	$(VPY) bench/bench_icp.py
	$(VPY) bench/bench_grid.py
	$(VPY) bench/bench_sim.py

clean:
	rm -rf build out
