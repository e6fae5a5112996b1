# The single source of truth for set-up and tests (README and .ci/run call these).
PYTHON ?= python3

.PHONY: install test test-slow bench calibrate-rigid calibrate-flexible precision-quick precision-paper

install:            ## install LIGGGHTS, LAMMPS (BPM) and barleydem with test extras
	PYTHON=$(PYTHON) bash scripts/install.sh

test:               ## default test run (real engines on tiny cases; < 15 min)
	$(PYTHON) -m pytest -q

test-slow:          ## long studies behind the `slow` marker
	$(PYTHON) -m pytest -q -m slow

bench:              ## pipeline overhead vs bare engine, side by side
	$(PYTHON) benchmarks/overhead_repose.py

precision-quick:    ## seed-to-seed scatter of quick-rigid (12 seeds, 2 at a time)
	$(PYTHON) benchmarks/repose_precision.py --scenario quick-rigid --seeds 12 --jobs 2

precision-paper:    ## seed-to-seed scatter of paper-rigid (5 seeds, all 450 stems; hours)
	$(PYTHON) benchmarks/repose_precision.py --scenario paper-rigid --seeds 5 --jobs 2
