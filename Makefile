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
FUZZ_APT_PACKAGES := clang
LINT_APT_PACKAGES := clang-format
FUZZ_SECONDS ?= 12        # per fuzz target in `make test` (two targets)
FUZZ_LONG_SECONDS ?= 600  # per fuzz target in `make fuzz`

.PHONY: all demo figures test test-cpp test-python test-asan bench firmware fuzz fuzz-quick fuzz-build setup deps clean lint format wheel wheel-test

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
	$(VPY) -m pip install -q --no-build-isolation -e ".[test,bench,serial]"

# ---------------------------------------------------------------- the two commands
demo: setup
	$(VENV)/bin/lidarmap demo --out $(OUT) --no-window

test: setup lint test-cpp test-python fuzz-quick

# The thesis's Figures 21-23 and 25-27 and Tables 2-3 from the virtual robot (about a minute).
FIGURES_OUT ?= out/figures
figures: setup
	$(VPY) -m lidarmap.thesis.figures --out $(FIGURES_OUT)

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

# ---------------------------------------------------------------- firmware
# The UNO sketch built with avr-g++ over the Arduino AVR core, then the firmware's host tests.
firmware: deps
	$(call ensure_apt,$(FIRMWARE_APT_PACKAGES))
	$(MAKE) -C firmware/uno
	cmake -S . -B build/cpp -DLIDARMAP_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release
	cmake --build build/cpp -j $(JOBS) --target firmware_tests
	ctest --test-dir build/cpp --output-on-failure -j $(JOBS) -R '^firmware[.]'

# libFuzzer (clang, with ASan and UBSan) on the X4 decoder and on the frame decoder + UNO loop:
# a bounded run in `make test`, a longer one in `make fuzz`. The corpus grows in build/fuzz.
fuzz-build: deps
	$(call ensure_apt,$(FUZZ_APT_PACKAGES))
	CXX=clang++ cmake -S . -B build/fuzz -DLIDARMAP_BUILD_FUZZERS=ON -DCMAKE_BUILD_TYPE=Debug >/dev/null
	cmake --build build/fuzz -j $(JOBS) --target fuzz_x4 fuzz_frames

define run_fuzz
	@mkdir -p build/fuzz/corpus/x4 build/fuzz/corpus/frames
	build/fuzz/firmware/fuzz_x4 -max_total_time=$(1) -print_final_stats=1 build/fuzz/corpus/x4 firmware/fuzz/seeds/x4
	build/fuzz/firmware/fuzz_frames -max_total_time=$(1) -print_final_stats=1 build/fuzz/corpus/frames firmware/fuzz/seeds/frames
endef

fuzz-quick: fuzz-build
	$(call run_fuzz,$(FUZZ_SECONDS))

fuzz: fuzz-build
	$(call run_fuzz,$(FUZZ_LONG_SECONDS))

# ---------------------------------------------------------------- lint and format
# `make lint`: ruff's lint rules (pyproject.toml) and ruff's formatter in check mode on all
# Python; clang-format in check mode on LINT_FORMAT_FILES (the C++ has not been formatted in
# bulk yet: once it has, that list becomes every C++ file; see CONTRIBUTING.md).
# `make format` formats every Python and C++ file.
PY_DIRS := python tests bench
CXX_FILES = $(shell git ls-files 'cpp/*.cpp' 'cpp/*.hpp' 'python/bindings/*.cpp' 'python/bindings/*.hpp' \
                'firmware/*.cpp' 'firmware/*.hpp' 'firmware/*.h' 'firmware/*.ino' 2>/dev/null)
LINT_FORMAT_FILES ?= \
  cpp/include/lidarmap/se2.hpp cpp/include/lidarmap/types.hpp cpp/include/lidarmap/kdtree.hpp \
  cpp/tests/synthetic.hpp cpp/tests/test_kdtree.cpp cpp/tests/test_raycast.cpp \
  firmware/lib/src/lidarmap_fw/messages.hpp
LINT_CXX = $(filter-out %.py,$(LINT_FORMAT_FILES))

lint: setup
	$(call ensure_apt,$(LINT_APT_PACKAGES))
	$(VENV)/bin/ruff check $(PY_DIRS)
	$(VENV)/bin/ruff format --check $(PY_DIRS)
	$(if $(LINT_CXX),clang-format --dry-run -Werror $(LINT_CXX))

format: setup
	$(call ensure_apt,$(LINT_APT_PACKAGES))
	$(VENV)/bin/ruff format $(PY_DIRS)
	clang-format -i $(CXX_FILES)

# ---------------------------------------------------------------- wheel
# `make wheel`: a manylinux wheel in dist/ (pip wheel, then auditwheel repair, which needs
# patchelf; both from PyPI), in the editable install's build directory, so that after
# `make setup` only what changed is compiled. `make wheel-test`: that wheel installed in a fresh venv and its
# `lidarmap demo` run with no compiler, CMake, Eigen or nanoflann on the PATH (tests/wheel_smoke.sh).
WHEEL_DIR ?= dist
wheel: deps $(VENV)/.tools
	$(VPY) -m pip install -q "auditwheel>=6" "patchelf>=0.17"
	rm -rf build/wheel-raw $(WHEEL_DIR)/lidarmap-*.whl
	$(VPY) -m pip wheel -q --no-deps --no-build-isolation -w build/wheel-raw .
	PATH="$(abspath $(VENV))/bin:$$PATH" $(VENV)/bin/auditwheel repair -w $(WHEEL_DIR) build/wheel-raw/lidarmap-*.whl

wheel-test: wheel
	bash tests/wheel_smoke.sh $(WHEEL_DIR)

# ---------------------------------------------------------------- extras
bench: setup
	$(VPY) bench/bench_icp.py
	$(VPY) bench/bench_grid.py
	$(VPY) bench/bench_sim.py
	$(VPY) bench/bench_link.py

clean:
	rm -rf build out dist
