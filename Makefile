# airmotor_sim: set-up, build, demo and tests in a self-contained venv.
#
# ROS 2 Jazzy comes from pinned PyPI wheels (requirements.txt) in .venv; the
# package itself is installed with colcon into install/, so everything that
# runs here runs the INSTALLED package with the real ament layout.

SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
.DEFAULT_GOAL := build

PYTHON      ?= python3
PIP_VERSION := 26.3
VENV        := $(CURDIR)/.venv
INSTALL     := $(CURDIR)/install
STAMP       := $(VENV)/.installed
# Hash of the physics sources whose kernels are in install/'s numba cache.
KERNEL_STAMP := $(INSTALL)/.kernel-sources

# DDS isolation for tests; override on the command line (make test ROS_DOMAIN_ID=7).
ROS_DOMAIN_ID ?= 42

# Environment of every target that runs code: colcon's install/setup.sh gives
# PYTHONPATH and AMENT_PREFIX_PATH for install/airmotor_sim; the venv root is
# the ament prefix of the ROS wheels, so it is appended. The venv's python and
# tools come first on PATH. `python -P` keeps the source tree (cwd) off
# sys.path, so `import airmotor_sim` is the installed copy.
RUN_ENV = . $(INSTALL)/setup.sh && \
	export AMENT_PREFIX_PATH="$${AMENT_PREFIX_PATH:+$$AMENT_PREFIX_PATH:}$(VENV)" \
	       PATH="$(VENV)/bin:$$PATH" \
	       ROS_LOG_DIR="$(CURDIR)/log/ros" \
	       MPLBACKEND=Agg

export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: venv build demo test test-fast bench clean distclean

venv: $(STAMP)

$(STAMP): requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --upgrade pip==$(PIP_VERSION)
	$(VENV)/bin/pip install -r requirements.txt
	touch $(VENV)/COLCON_IGNORE
	touch $@

# Always re-run colcon (a rebuild takes a few seconds): the install tree is a
# copy of the sources, so it must follow every edit. PYTHONDONTWRITEBYTECODE
# is dropped for the build only, so setuptools byte-compiles the install
# tree instead of warning that it can't.
build: $(STAMP)
	PATH="$(VENV)/bin:$$PATH" VIRTUAL_ENV="$(VENV)" \
	  env -u PYTHONDONTWRITEBYTECODE $(VENV)/bin/colcon --log-base log build \
	    --paths . --build-base build --install-base install \
	    --event-handlers desktop_notification- status-
	@# colcon copies the sources (through build/) but never deletes: a module removed or
	@# moved in the sources would stay importable from install/. Remove those copies.
	@for site in $(INSTALL)/airmotor_sim/lib/python3*/site-packages/airmotor_sim \
	    $(CURDIR)/build/airmotor_sim/build/lib/airmotor_sim; do \
	  [ -d "$$site" ] || continue; \
	  (cd "$$site" && find . -name '*.py' | while read -r module; do \
	    [ -e "$(CURDIR)/airmotor_sim/$$module" ] || { rm -f "$$module"; echo "removed stale $$module"; }; \
	  done); \
	done
	@# numba's cache checks only the source file of each cached function, not the files
	@# of the kernels it calls: after an edit, compiled code of an unchanged file would
	@# keep the old kernels of a changed one. So when a physics source changed, the cache
	@# is emptied and refilled with what a node runs, as motor_node's first start would
	@# (half a minute): no test or demo pays it inside its own time limits.
	@sources=$$(cat airmotor_sim/physics/*.py | sha256sum); \
	if [ "$$sources" != "$$(cat $(KERNEL_STAMP) 2>/dev/null)" ]; then \
	  echo 'physics sources changed: recompiling the kernel cache'; \
	  find $(INSTALL) \( -name '*.nbi' -o -name '*.nbc' \) -delete; \
	  $(RUN_ENV) && python -P -c 'from airmotor_sim.driver.warmup import warm_up; \
	    from airmotor_sim.driver.node_config import NodeConfig; \
	    from airmotor_sim.physics.params import MotorParams; \
	    warm_up(MotorParams(), NodeConfig())'; \
	  echo "$$sources" > $(KERNEL_STAMP); \
	fi

# Starts motor_node and drives it open loop for a few seconds (airmotor_sim/harness/demo.py).
demo: build
	mkdir -p out
	$(RUN_ENV) && export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST && \
	python -P -m airmotor_sim.harness.demo --record out/demo_bag --plot out/demo.png

# PYTEST_ARGS selects tests (make test PYTEST_ARGS='test/test_model.py -k reverse').
# PYTEST_WORKERS pytest-xdist workers: the tests that start ROS 2 run one after the
# other in one of them (test/conftest.py), the rest in the other; 0 runs all in one.
PYTEST_WORKERS ?= 2
test: build
	$(RUN_ENV) && \
	export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) && \
	python -P -m pytest -n $(PYTEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

# The tests that start no DDS participant and no node process (well under a minute).
test-fast: build
	$(RUN_ENV) && \
	export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) && \
	python -P -m pytest -n $(PYTEST_WORKERS) -m 'not ros' $(PYTEST_ARGS)

# Benchmarks against the installed package (offline, then the real nodes over DDS);
# figures to out/.
bench: build
	mkdir -p out/bench
	$(RUN_ENV) && \
	export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) && \
	python -P bench/offline.py --output out/bench/offline.csv && \
	python -P bench/accuracy.py --output out/bench/accuracy.csv && \
	python -P bench/batch.py --output out/bench/batch.csv && \
	python -P bench/scaling.py --output out/bench/scaling.csv && \
	python -P bench/characteristics.py --output out/bench/characteristics.csv && \
	python -P bench/realtime.py --output out/bench/realtime.csv && \
	python -P bench/startup.py --output out/bench/startup.csv && \
	python -P bench/closed_loop.py --ros --output out/bench/closed_loop.csv && \
	python -P bench/controller.py --output out/bench/controller.csv && \
	python -P bench/sim_time.py --output out/bench/sim_time.csv && \
	python -P bench/flood.py --output out/bench/flood.csv && \
	python -P bench/soak.py && \
	python -P bench/realistic.py --output out/bench/realistic.csv && \
	python -P bench/cells.py --output out/bench/cells.csv --figures out/bench/cells

clean:
	rm -rf build install log out

distclean: clean
	rm -rf $(VENV)

# Print the run-time environment (debug aid).
.PHONY: env
env: build
	$(RUN_ENV) && env | grep -E '^(AMENT_PREFIX_PATH|PYTHONPATH|PATH|COLCON_PREFIX_PATH|ROS_[A-Z_]*|MPLBACKEND)=' | sort
