# bemdem: the two commands of the README.
#   make demo  - the paper's cavity example end to end (assemble, run, plots)
#   make test  - installs what a fresh Debian machine lacks, then runs the whole test suite
# Tests run optimised (--release): numerics tests are far too slow unoptimised.

CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: test demo deps bench pyenv python-test pyextras slurm

deps:
	@if ! command -v pkg-config >/dev/null 2>&1 || ! pkg-config --exists hdf5; then \
	  echo "bemdem needs the HDF5 C library and pkg-config: installing libhdf5-dev pkg-config"; \
	  if command -v apt-get >/dev/null 2>&1; then \
	    $(SUDO) apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq libhdf5-dev pkg-config >/dev/null || { \
	      echo "could not install; run: sudo apt-get install -y libhdf5-dev pkg-config"; exit 1; }; \
	  else \
	    echo "no apt-get here; install HDF5 >= 1.10 development files and pkg-config, e.g."; \
	    echo "  sudo apt-get install -y libhdf5-dev pkg-config   (Debian/Ubuntu)"; exit 1; \
	  fi; \
	fi

# Best effort: a private Python environment (target/pyenv) with maturin and pytest (the bemdem
# Python package and its tests, python/), grpcio (the gRPC client example), h5py, matplotlib
# (the plotting example) and scipy (the Lamb reference, data/studies/lamb-strip.py). Without
# python3 or pip here the Python tests say they skipped.
PY_PACKAGES := maturin patchelf pytest grpcio grpcio-tools h5py matplotlib numpy scipy
PYENV := target/pyenv
pyenv:
	@[ -x $(PYENV)/bin/python ] && $(PYENV)/bin/python -c "import grpc, grpc_tools, h5py, matplotlib, pytest, scipy" 2>/dev/null && [ -x $(PYENV)/bin/maturin ] || { \
	  { python3 -m venv $(PYENV) >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	    $(SUDO) apt-get install -y -qq python3 python3-venv >/dev/null 2>&1 && python3 -m venv $(PYENV) >/dev/null 2>&1; }; } && \
	  timeout 600 $(PYENV)/bin/pip install --quiet $(PY_PACKAGES) >/dev/null 2>&1 && \
	  echo "Python: $(PY_PACKAGES) installed in $(PYENV)"; } || \
	  echo "Python: not all of $(PY_PACKAGES) (python3 -m venv or pip unavailable); the Python tests will skip"

# Optional Python packages: GrainLearning (the calibration example) and vtk (ParaView's readers,
# for the frame tests); the tests that need them run when they install and say so when not.
PY_EXTRAS := grainlearning vtk
pyextras: pyenv
	@for p in $(PY_EXTRAS); do $(PYENV)/bin/python -c "import $$p" 2>/dev/null || \
	  { timeout 600 $(PYENV)/bin/pip install --quiet $$p >/dev/null 2>&1 && echo "Python: $$p installed"; } || \
	  echo "Python: $$p could not be installed; the tests that need it will skip"; done

# The bemdem Python package: built into target/pyenv by maturin from the same Rust code as the
# binaries (release profile, same target directory), then its tests (python/tests) and the
# Python examples' tests. Needs the binaries of `cargo test --release` (the tests compare).
python-test:
	@if [ ! -x $(PYENV)/bin/maturin ]; then echo "skipped: the Python package's tests (no $(PYENV) with maturin; see make pyenv)"; else \
	  VIRTUAL_ENV=$(CURDIR)/$(PYENV) PATH=$(CURDIR)/$(PYENV)/bin:$$PATH $(PYENV)/bin/maturin develop --release --quiet -m python/Cargo.toml && \
	  $(PYENV)/bin/python -m pytest -q -rs python/tests && $(PYENV)/bin/python -m pytest -q -rs examples/python/tests && $(PYENV)/bin/python -m pytest -q -rs data/studies/tests; fi

# Best effort: a one-node Slurm cluster for the Slurm backends' tests (installs Debian's
# slurmctld, slurmd, slurm-client and munge; needs root or sudo). Without it those tests say
# they skipped.
slurm:
	@bash data/slurm/single-node.sh && echo "Slurm: a one-node cluster is up (sinfo)" || \
	  echo "Slurm: no one-node cluster here (data/slurm/single-node.sh failed); the Slurm tests will skip"

test: deps
	-@$(MAKE) --no-print-directory slurm
	-@$(MAKE) --no-print-directory pyenv
	-@$(MAKE) --no-print-directory pyextras
	$(CARGO) test --workspace --release --exclude bemdem-python
	@$(MAKE) --no-print-directory python-test

demo: deps
	$(CARGO) run --release -p dem-runner -- demo cavity --out out/demo-cavity

# DEM throughput on bonded square lattices (one process per size, so the peak RSS is its own).
# The YADE peer (apt-get install yade) runs the same lattice: see ../shared/peers/yade/README.md.
bench: deps
	$(CARGO) build --release -p dem-runner
	@for n in 10000 100000 1000000; do for t in 1 2; do \
	  ./target/release/dem-runner bench-dem --particles $$n --threads $$t --steps 100; done; done
