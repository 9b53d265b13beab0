# pecgen: `make demo` and `make test` each set up everything on a fresh Debian machine.
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
SPEC  ?= spec/pmlkboostevm.yaml
# Debian packages: the C compiler, the 16-bit-int cross check (avr-gcc + simavr),
# valgrind for the instruction-count benchmarks, ngspice for the netlist check, cppcheck for
# the static analysis of the generated C.
APT_PACKAGES := gcc make valgrind gcc-avr avr-libc simavr ngspice cppcheck cmake binutils
APT_TOOLS    := gcc make valgrind avr-gcc simavr ngspice cppcheck cmake nm

.PHONY: all install demo test test-slow test-all bench docs regen apt clean

all: test

apt:
	@missing=""; for t in $(APT_TOOLS); do command -v $$t >/dev/null 2>&1 || missing="$$missing $$t"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages (missing:$$missing)"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $(APT_PACKAGES) >/dev/null; \
	fi

$(STAMP): pyproject.toml
	@command -v python3 >/dev/null || { echo "python3 is required"; exit 1; }
	@python3 -c "import ensurepip" 2>/dev/null || { SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  echo "installing python3-venv (Debian's python3 has no venv without it)"; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq python3-venv >/dev/null; }
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: apt $(STAMP)

# `pecgen build` exits 1 on a FAIL verdict (the report says which check failed) and 2 on an
# error: the demo shows the verdict and fails only on an error.
demo: install
	@rc=0; $(VENV)/bin/pecgen build $(SPEC) || rc=$$?; [ $$rc -le 1 ] || exit $$rc

# the test suite on every core (pytest-xdist), less the long runs marked `slow` (sanitizer and
# static-analysis sweeps, the examples' builds, simavr, the wheel): `make test-slow` runs those,
# and CI runs both (.ci/run)
# (at most 4: each worker loads torch and compiles the shipped spec)
WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)
test: install
	$(PY) -m pytest -n $(WORKERS) -m "not slow"

test-slow: install
	$(PY) -m pytest -n $(WORKERS) -m slow

test-all: test test-slow

bench: install
	$(PY) bench/bench_step_instructions.py
	$(PY) bench/bench_generate_time.py
	$(PY) bench/bench_sil_throughput.py
	$(PY) bench/bench_pinn.py
	$(PY) bench/bench_drift.py
	$(PY) bench/bench_drift.py --scenario saturation_100_to_15
	$(PY) bench/bench_health.py --limit
	$(PY) bench/bench_audit.py
	$(PY) bench/bench_fuzz.py
	$(PY) bench/bench_firmware_loop.py
	$(PY) bench/bench_designs.py
	$(PY) bench/bench_identifier.py
	$(PY) bench/bench_baselines.py
	$(PY) bench/bench_sweep.py

docs: install
	$(PY) -c "from codegen.emit.docs import write_docs; from codegen.spec.parse import load_spec; write_docs(load_spec('$(SPEC)'))"

regen: install
	for s in spec/*.yaml; do $(VENV)/bin/pecgen generate $$s; done

clean:
	rm -rf build .pytest_cache
