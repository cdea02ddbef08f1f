# HARD RULE: DDS discovery never leaves loopback. `override` keeps a command-line or
# environment value from replacing it; static peers and a discovery server would reach
# other hosts whatever the range, so they are removed from every recipe's environment.
export override ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
unexport ROS_STATIC_PEERS ROS_DISCOVERY_SERVER

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
PKGS := pam_model pam_interfaces pam_controller pam_sim
STAMP := $(VENV)/.stamp
DEPS := 'ros-jazzy-rclpy[fastrtps]' ros-jazzy-common-interfaces numpy scipy pytest pytest-xdist \
	hypothesis pyyaml rosbags matplotlib colcon-common-extensions 'dask[distributed]' \
	'pymodbus>=3.10,<4' 'pyserial>=3.5' 'cython>=3.0' 'ruff>=0.15' yourdfpy
# pam_model compiles its per-step kernel and pam_interfaces its message layouts at install (their
# pyproject.toml, src/pam_model/native_build.py; Cython here too for colcon)
PKG_FILES := Makefile $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml) \
	src/pam_model/pyproject.toml src/pam_interfaces/pyproject.toml src/pam_model/native_build.py \
	src/pam_interfaces/pam_interfaces/wire.py \
	$(wildcard src/pam_model/pam_model/kernel/*.py src/pam_model/pam_model/kernel/*.pxd)

MUTATION_TOOLS := cosmic-ray==8.9.0
MUTATION_STAMP := $(VENV)/.mutation-stamp
MUTATION_TARGETS ?= command_guard sliding_mode laws pam_model
MUTATION_SINCE ?=

.PHONY: setup test test-fast lint demo bench mutation mutation-setup clean

setup: $(STAMP)

# Editable installs go through pip's PEP 660 path (setuptools >= 64 in pip's isolated
# build env). That path ignores setup.cfg's [develop] script_dir, which only
# `setup.py develop` (colcon --symlink-install) reads, so the console scripts land in
# $(BIN) as usual, while colcon still installs them to lib/<pkg> for `ros2 run`.
$(STAMP): $(PKG_FILES)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install $(DEPS)
	$(BIN)/python -m pip install $(foreach p,$(PKGS),-e src/$(p))
	$(BIN)/pam-arm --version
	touch $@

# The test processes keep compiled bytecode (in __pycache__, ignored by git; `make clean` removes it) even
# where the environment sets PYTHONDONTWRITEBYTECODE: pytest stores its assertion-rewritten test modules
# only as bytecode, so without it every run and every xdist worker rewrites and compiles all of test/ again
# (about 4 s a process on a 2-core machine), and every CLI a test starts compiles the sources anew. Not
# PYTHONPYCACHEPREFIX: Python then ignores the bytecode pip installed, and on a fresh clone each of the first
# node processes compiled numpy, scipy and rclpy again (3.8 s against 0.85 s to import a node's modules).
TEST_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONDONTWRITEBYTECODE=

test: $(STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest -q --require-ros test $(wildcard src/*/test)

# Every test that starts no ROS process (-m "not graph"), on two pytest-xdist workers: the machine's
# two cores. Two workers pay only where both cores are free; on a machine other work keeps busy
# TEST_WORKERS=0 (one process) is faster. The tests that may open a DDS participant share
# one worker (test/conftest.py, --dist loadgroup). `make test` runs these too, in one process.
TEST_WORKERS ?= 2
test-fast: $(STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest -q --require-ros -m "not graph" -n $(TEST_WORKERS) \
		--dist loadgroup test

# ruff with ROS 2's ament_flake8 / ament_pep257 rules (ruff.toml); also run by `make test`
# (test/project/test_lint.py).
LINT_PATHS := src test bench scripts mutation
lint: $(STAMP)
	$(BIN)/ruff check $(LINT_PATHS)

# The paper's scenario through the ROS 2 graph (both controllers, recorded, reported vs Table 3).
# Its own ROS_DOMAIN_ID (1..100 from the shell's pid) unless one is set, so that concurrent runs
# on one machine stay apart.
demo: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( 1 + $$$$ % 100 ))} \
		$(BIN)/pam-arm demo --out out

# Every bench/*.py through one driver (bench/README.md), its table written to docs/performance.md;
# e.g. make bench BENCH_ARGS="--json bench.json", or BENCH_ARGS="--only batch" to renew those rows
bench: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(BIN)/python bench/run_all.py --write-docs docs/performance.md $(BENCH_ARGS)

# Mutation testing (not part of `make test`; CPU-heavy, minutes to hours per target): cosmic-ray
# mutates each module of mutation/<target>.toml in place, one mutant at a time, and runs that
# target's fast tests; out/mutation/<target>.txt lists the survivors. Skipped without a run: the
# mutants inside annotations (mutation/annotations_filter.py) and a toml's operators-filter. Run
# nothing else from this tree meanwhile (the sources are mutated while it runs).
# E.g. make mutation MUTATION_TARGETS=command_guard. MUTATION_SINCE=<git revision> runs only the
# mutants on lines changed since that revision (cosmic-ray's git filter), e.g. on a branch:
# make mutation MUTATION_TARGETS=sliding_mode MUTATION_SINCE=main
mutation-setup: $(MUTATION_STAMP)

$(MUTATION_STAMP): $(STAMP)
	$(BIN)/python -m pip install $(MUTATION_TOOLS)
	touch $@

mutation: $(MUTATION_STAMP)
	mkdir -p out/mutation
	set -e; for t in $(MUTATION_TARGETS); do \
		cfg=mutation/$$t.toml; \
		if [ -n "$(MUTATION_SINCE)" ]; then cfg=out/mutation/$$t-since.toml; \
			{ cat mutation/$$t.toml; printf '\n[cosmic-ray.filters.git-filter]\nbranch = "%s"\n' "$(MUTATION_SINCE)"; } > $$cfg; fi; \
		rm -f out/mutation/$$t.sqlite; \
		$(BIN)/cosmic-ray init $$cfg out/mutation/$$t.sqlite; \
		$(BIN)/cr-filter-operators out/mutation/$$t.sqlite $$cfg; \
		$(BIN)/python mutation/annotations_filter.py out/mutation/$$t.sqlite; \
		if [ -n "$(MUTATION_SINCE)" ]; then $(BIN)/cr-filter-git --config $$cfg out/mutation/$$t.sqlite; fi; \
		$(BIN)/cosmic-ray --verbosity WARNING exec $$cfg out/mutation/$$t.sqlite; \
		$(BIN)/cr-report --show-diff --surviving-only out/mutation/$$t.sqlite > out/mutation/$$t.txt; \
		tail -n 3 out/mutation/$$t.txt; \
	done

clean:
	rm -rf $(VENV) build install log out .pytest_cache .hypothesis src/*/*.egg-info
	find . -name __pycache__ -not -path './.git/*' -prune -exec rm -rf {} +
