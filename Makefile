# The single source of truth for set-up and tests (README and .ci/run call these).
PYTHON ?= python3
BARLEYDEM ?= $(PYTHON) -c 'from barleydem.cli import main; main()'
JOBS ?=

.PHONY: install test test-slow bench calibrate-rigid calibrate-flexible calibrate-tiny precision-quick precision-paper precision-paper-300 bend-speed-study diagnose-twin-tiny diagnose-twins diagnose-study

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

diagnose-twin-tiny: ## real-engine twin on tiny-flexible: withhold a 1 mm sag, diagnose it (~40 short runs)
	$(BARLEYDEM) synth flexible --scenario tests/data/scenarios/tiny-flexible.toml --effect initial_bow=-1 \
	    --store campaigns/store --out campaigns/twin-tiny/bow.csv $(if $(JOBS),--jobs $(JOBS))
	$(BARLEYDEM) diagnose flexible --scenario tests/data/scenarios/tiny-flexible.toml --physical campaigns/twin-tiny/bow.csv \
	    --store campaigns/store --campaign campaigns/twin-tiny $(if $(JOBS),--jobs $(JOBS))
	$(PYTHON) -c "import json, sys; d = json.load(open('campaigns/twin-tiny/gap.json')); print(d['verdict']); \
	    print('runs', d['runs']['total'], 'wall s', d['wall_s']); sys.exit(0 if d['cause'] == 'initial_bow' else 1)"

diagnose-twins:     ## the flexible twin study on diagnose-flexible (one twin per candidate + a null twin)
	$(PYTHON) benchmarks/gap_twins.py --scenario diagnose-flexible --out campaigns/twins \
	    --condition span_mm=30 --condition span_mm=22 --condition span_mm=34 --jobs $(or $(JOBS),2)

diagnose-study:     ## the diagnosis on the study's published physical data (quick-flexible, 40 mm span)
	$(BARLEYDEM) diagnose flexible --scenario quick-flexible --physical barleydem/data/study_physical.csv \
	    --store campaigns/store --campaign campaigns/diagnose-study $(if $(JOBS),--jobs $(JOBS))
