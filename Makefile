# granchain: every target builds its own .venv from nothing but python3.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements.lock

.PHONY: install lock test demo bench bench-store bench-deflection bench-lammps bench-peers sobol lint clean

# The exact versions of requirements.lock, every one (pip, the build backend, every runtime
# and test dependency), into a venv emptied first (--clear: nothing of an older lock stays):
# nothing is resolved, so a new numpy or numba on PyPI cannot change the bits of a history.
# pip check fails when pyproject.toml needs a package the lock lacks.
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv --clear $(VENV)
	$(BIN)/pip install --quiet "$$(grep '^pip==' $(LOCK))"
	$(BIN)/pip install --quiet --no-deps -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/pip check || { echo "$(LOCK) does not hold what pyproject.toml needs: run make lock"; exit 1; }
	touch $(STAMP)

install: $(STAMP)

# requirements.lock anew: the newest versions pyproject.toml allows (with the test extra),
# resolved by pip in a scratch venv of $(PYTHON), written whole or not at all. Then run
# make test, and compare a sweep's store with one of the old lock
# (benchmarks/compare_stores.py): a new numpy or numba may change the last bits.
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install --quiet --upgrade pip setuptools wheel
	.venv-lock/bin/pip install --quiet -e ".[test]"
	.venv-lock/bin/pip check
	{ echo "# The exact versions make install installs (make lock refreshes them), resolved on"; \
	  echo "# $$(.venv-lock/bin/python -c 'import platform as p; print("Python", p.python_version(), p.system(), p.machine())') on $$(date +%Y-%m-%d)."; \
	  .venv-lock/bin/pip freeze --all --exclude-editable | LC_ALL=C sort -f; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf .venv-lock

# one pytest worker per core (pytest-xdist): the suite is about 17 CPU-minutes, serial it
# would not fit CI's 15 on the 2-core machine; --durations lists the slowest tests
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal --durations=60

demo: $(STAMP)
	$(BIN)/granchain sweep configs/paper.yaml
	$(BIN)/granchain report results/paper.h5 -o reports/paper

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# the store at 10^2, 10^4 and 10^5 synthetic runs: commit cost, show/report/check time and
# memory (docs/performance.md, "The store at scale"; about 15 min on a loaded 2-core machine)
bench-store: $(STAMP)
	$(BIN)/python benchmarks/bench_store.py

# the maximum deflection's ensemble convergence, the study of docs/accuracy.md: four calls
# (about 35 min together on 2 cores; resumable: run it again after a stop)
bench-deflection: $(STAMP)
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers light --settings "default,dt/2,mesh x2"
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers heavy --replicas-heavy 400 --settings "default,dt/2"
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers heavy --replicas-heavy 100 --settings "default,dt/4"
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers light --settings "default,slow x1"
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers heavy --replicas-heavy 200 --settings "default,slow x1"
	$(BIN)/python benchmarks/deflection_ensemble.py --strikers heavy --replicas-heavy 800 --settings "default,mesh x2"

# A tapered chain's wall force and leading pulse against LAMMPS (docs/accuracy.md, "A
# tapered chain against LAMMPS"): LAMMPS's PyPI wheel with its mpi extra and the mpich wheel that extra brings
# (libmpi.so.12, which the wheel's lmp puts on its library path), pinned, in a venv of its
# own, run serially by benchmarks/lammps_tapered.py (about 1 min with the download). Not CI.
LAMMPS_VENV := .venv-lammps
LAMMPS_PINS := "lammps[mpi]==2025.7.22.4.0" "mpich==5.0.2"

$(LAMMPS_VENV)/.installed:
	$(PYTHON) -m venv --clear $(LAMMPS_VENV)
	$(LAMMPS_VENV)/bin/pip install --quiet $(LAMMPS_PINS)
	touch $@

bench-lammps: $(STAMP) $(LAMMPS_VENV)/.installed
	$(BIN)/python benchmarks/lammps_tapered.py --lmp $(LAMMPS_VENV)/bin/lmp

# the paper's straight chain in LAMMPS and in chain1d, one run: CPU cost per step (by the
# difference of two run lengths) and per run, and the histories' difference; then dem-fe's
# step against a minimal numba loop of the same equations (issue 25 item 5;
# docs/performance.md, "Side by side with LAMMPS")
bench-peers: $(STAMP) $(LAMMPS_VENV)/.installed
	$(BIN)/python benchmarks/lammps_peers.py --lmp $(LAMMPS_VENV)/bin/lmp
	$(BIN)/python benchmarks/dem_fe_minimal.py

# Sobol' indices of the energy ratio and the maximum deflection at Delta = 40.5 mm, light and
# heavy strikers (configs/paper_sobol.yaml: Saltelli N = 64, D = 9, N (D + 2) = 704 rows per
# scene, 2688 distinct runs; 6 min on 2 cores under numerics version 5, docs/performance.md;
# resumable: run it again after a stop)
sobol: $(STAMP)
	$(BIN)/granchain sweep configs/paper_sobol.yaml
	$(BIN)/python -m granchain.report.sensitivity results/paper_sobol.h5 reports/paper_sobol

lint: $(STAMP)
	$(BIN)/ruff check granchain cli tests benchmarks

# every cache: the venv, compiled kernels (granchain/core/__pycache__/kernels-<source hash>,
# and the user-level fallback ~/.cache/granchain), bytecode, tool caches
clean:
	rm -rf $(VENV) .venv-lock .venv-lammps reports .pytest_cache .ruff_cache .hypothesis $${XDG_CACHE_HOME:-$$HOME/.cache}/granchain
	find . -name __pycache__ -not -path './.git/*' -prune -exec rm -rf {} +

# issue 17's study (docs/validation.md, "The study"): the paper's and the full model against
# the paper's measurements, read from tests/data/yang2012_measured.csv (the repository's copy
# of the shared data folder's file), the mechanism attribution at 40.5 mm, the two-stage
# calibration (writes configs/calibrated.yaml) and its prediction over the paper's matrix;
# tables and figures in docs/validation/ (under numerics version 5 about 7 min on 2 cores,
# docs/validation.md; resumable: run it again after a stop)
.PHONY: validation
validation: $(STAMP)
	$(BIN)/python benchmarks/validation_study.py --steps paper,attribution,calibrate,compare
	$(BIN)/python benchmarks/validation_study.py --steps prediction --rel-step 5e-2
	$(MAKE) validation3d

# issue 26's study in three dimensions (docs/validation.md, "f. The study in three
# dimensions"): the rig on dem3d-fe (configs/rig3d.yaml), the attribution of the holder's
# mechanisms at 40.5 mm, where the chain leaves free tubes, the two-stage calibration
# (writes configs/calibrated3d.yaml), the run-to-run spread, the comparison with the data
# and the prediction at 11.4 and 24.1 mm and of the straight chain (budget in
# docs/validation.md section f; resumable); then the same on the holder whose side pairs
# are tied (section f.6: writes configs/calibrated3d_tied.yaml)
.PHONY: validation3d
validation3d: $(STAMP)
	$(BIN)/python benchmarks/validation_study3d.py --steps attribution,escape,calibrate,spread,compare,prediction
	$(BIN)/python benchmarks/validation_study3d.py --holder tied --steps attribution,calibrate,slice,spread,prediction,compare
