# bemdem: the two commands of the README.
#   make demo  - the paper's cavity example end to end (assemble, run, plots)
#   make test  - installs what a fresh Debian machine lacks, then runs the whole test suite
# Tests run optimised (--release): numerics tests are far too slow unoptimised.

CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: test demo deps bench pyenv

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

# Best effort: a private Python environment with grpcio (the gRPC client example) and h5py,
# matplotlib (the plotting example), for the tests of examples/python; they say they skipped
# when there is none.
PY_PACKAGES := grpcio grpcio-tools h5py matplotlib numpy
pyenv:
	@[ -x target/pyenv/bin/python ] && target/pyenv/bin/python -c "import grpc, grpc_tools, h5py, matplotlib" 2>/dev/null || { \
	  { python3 -m venv target/pyenv >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	    $(SUDO) apt-get install -y -qq python3-venv >/dev/null 2>&1 && python3 -m venv target/pyenv >/dev/null 2>&1; }; } && \
	  timeout 300 target/pyenv/bin/pip install --quiet $(PY_PACKAGES) >/dev/null 2>&1 && \
	  echo "Python examples: $(PY_PACKAGES) installed in target/pyenv"; } || \
	  echo "Python examples: not all of $(PY_PACKAGES) (python3 -m venv or pip unavailable); their tests will skip"

test: deps
	-@$(MAKE) --no-print-directory pyenv
	$(CARGO) test --workspace --release

demo: deps
	$(CARGO) run --release -p dem-runner -- demo cavity --out out/demo-cavity

# DEM throughput on bonded square lattices (one process per size, so the peak RSS is its own).
# The YADE peer (apt-get install yade) runs the same lattice: see ../shared/peers/yade/README.md.
bench: deps
	$(CARGO) build --release -p dem-runner
	@for n in 10000 100000 1000000; do for t in 1 2; do \
	  ./target/release/dem-runner bench-dem --particles $$n --threads $$t --steps 100; done; done
