# The single source of truth for set-up and tests (README and .ci/run call these).
PYTHON ?= python3
BARLEYDEM ?= $(PYTHON) -c 'from barleydem.cli import main; main()'
JOBS ?=

.PHONY: install test test-slow bench calibrate-rigid calibrate-flexible calibrate-tiny precision-quick precision-paper precision-paper-300 merit-paper-300 bend-speed-study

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

precision-paper-300: ## seed-to-seed scatter of paper-rigid-300 (5 seeds, the physical 300 stems; ~75 CPU-min)
	$(PYTHON) benchmarks/repose_precision.py --scenario paper-rigid-300 --seeds 5 --jobs 2

merit-paper-300:    ## repose estimators' figure of merit: x2 0.5 vs 0.9 on shared packings, seeds 2001-2012 (~4 CPU-h; resumable)
	$(PYTHON) benchmarks/repose_pairs.py --scenario paper-rigid-300 --factor x2 --points 0.5 0.9 --seeds 2001-2012 --set packing=shared --out runs/merit --jobs $(or $(JOBS),1)
	$(PYTHON) benchmarks/repose_estimators.py runs/merit --set B=2001-2012

calibrate-rigid:    ## the rigid calibration (repose, quick-rigid) on LIGGGHTS; rerun to resume
	$(BARLEYDEM) calibrate rigid --scenario quick-rigid --campaign campaigns/quick-rigid $(if $(JOBS),--jobs $(JOBS))

calibrate-flexible: ## the flexible calibration (bend, quick-flexible) on LAMMPS; rerun to resume
	$(BARLEYDEM) calibrate flexible --scenario quick-flexible --campaign campaigns/quick-flexible $(if $(JOBS),--jobs $(JOBS))

calibrate-tiny:     ## real-engine end-to-end calibration on a 12-stem, 2-factor case (up to 76 short runs)
	$(BARLEYDEM) calibrate rigid --scenario tests/data/scenarios/tiny-calibrate-rigid.toml \
	    --campaign campaigns/tiny-calibrate-rigid $(if $(JOBS),--jobs $(JOBS)); rc=$$?; \
	  $(PYTHON) -c "import json; d = json.load(open('campaigns/tiny-calibrate-rigid/calibration.json')); \
	    print(d['status'], '|', d['message']); print('runs per stage:', d['run_counts'], 'wall s:', d['wall_s'])"; \
	  test $$rc -eq 0 -o $$rc -eq 3

bend-speed-study:   ## quasi-static check: bend peak load vs indenter speed (halving), quick-flexible
	$(PYTHON) benchmarks/bend_speed_study.py --scenario quick-flexible --factors 2,1,0.5,0.25
