# The single source of truth for set-up and tests (README and .ci/run call these).
PYTHON ?= python3
BARLEYDEM ?= $(PYTHON) -c 'from barleydem.cli import main; main()'
JOBS ?=

.PHONY: help install test test-slow test-bench bench bench-startup calibrate-rigid calibrate-rigid-paper calibrate-flexible calibrate-tiny \
        calibrate-tiny-rigid calibrate-tiny-rigid-study calibrate-rigid-paper-emulator rigid-twins peers-rigid blind-twins-real calibrate-tiny-flexible precision-quick precision-paper precision-paper-450 merit-paper-300 \
        bend-speed-study peers-flexible diagnose-twin-tiny diagnose-twin-tiny-rigid diagnose-twins diagnose-twins-rigid \
        diagnose-study diagnose-study-rigid

help:               ## this list: every target and what it does
	@awk 'BEGIN {FS = ":[^#]*## "} /^[a-z0-9-]+:[^=]*## / {printf "  %-26s %s\n", $$1, $$2}' $(firstword $(MAKEFILE_LIST))

install:            ## install LIGGGHTS, LAMMPS (BPM) and barleydem with test extras
	PYTHON=$(PYTHON) bash scripts/install.sh

test:               ## default test run (real engines on tiny cases; < 15 min)
	$(PYTHON) -m pytest -q --durations=15

test-slow:          ## long studies behind the `slow` marker
	$(PYTHON) -m pytest -q -m slow

test-bench:         ## tests of optional benchmark peers (needs pip install -e '.[bench]')
	$(PYTHON) -m pytest -q -m bench

bench:              ## pipeline overhead vs bare engine, side by side
	$(PYTHON) benchmarks/overhead_repose.py

bench-startup:      ## start-up of `barleydem --help`, each command's --help and `params`, beside `python -c pass`
	$(PYTHON) benchmarks/cli_startup.py --all

peers-flexible:     ## barleydem vs random search, CMA-ES, GrainLearning on quick-flexible (~750 runs, ~11 CPU-hours; needs .[bench]); rerun to resume
	$(PYTHON) benchmarks/peers.py --scenario quick-flexible --out runs/peers-quick-flexible --budget 80 --repeats 5 --gl-repeats 2 --jobs 2

precision-quick:    ## seed-to-seed scatter of quick-rigid (12 seeds, 2 at a time)
	$(PYTHON) benchmarks/repose_precision.py --scenario quick-rigid --seeds 12 --jobs 2

precision-paper:    ## seed-to-seed scatter of paper-rigid-300, the paper scenario (5 seeds, the physical 300 stems; ~75 CPU-min)
	$(PYTHON) benchmarks/repose_precision.py --scenario paper-rigid-300 --seeds 5 --jobs 2

precision-paper-450: ## the study's 450-stem reproduction, paper-rigid (5 seeds; hours; the compacted column stands)
	$(PYTHON) benchmarks/repose_precision.py --scenario paper-rigid --seeds 5 --jobs 2

merit-paper-300:    ## repose estimators' figure of merit: x2 0.5 vs 0.9 on shared packings, seeds 2001-2012 (~4 CPU-h; resumable)
	$(PYTHON) benchmarks/repose_pairs.py --scenario paper-rigid-300 --factor x2 --points 0.5 0.9 --seeds 2001-2012 --set packing=shared --out runs/merit --jobs $(or $(JOBS),1)
	$(PYTHON) benchmarks/repose_estimators.py runs/merit --set B=2001-2012

calibrate-rigid:    ## the rigid calibration (repose, quick-rigid: 180 stems, 4 seeds a point; pilot + screening 3.2 CPU-h measured with the study's 3.87 MPa stems, about half with today's 1 MPa, the rest per the screening) on LIGGGHTS; rerun to resume
	$(BARLEYDEM) calibrate rigid --scenario quick-rigid --campaign campaigns/quick-rigid $(if $(JOBS),--jobs $(JOBS))

calibrate-flexible: ## the flexible calibration (bend, quick-flexible) on LAMMPS; rerun to resume
	$(BARLEYDEM) calibrate flexible --scenario quick-flexible --campaign campaigns/quick-flexible $(if $(JOBS),--jobs $(JOBS))

calibrate-rigid-paper-emulator: ## the emulator method on paper-rigid-300 (x2, x3, x5; up to 85 runs on 25 packings); rerun to resume, also on another machine (its runs carried in docs/data/stores)
	scripts/carry_store.sh docs/data/stores/paper-rigid-300-emulator.tar.gz campaigns/paper-rigid-300-emulator/runs 10 -- \
	    $(BARLEYDEM) calibrate rigid --method emulator --scenario paper-rigid-300 --campaign campaigns/paper-rigid-300-emulator $(if $(JOBS),--jobs $(JOBS))

rigid-twins:        ## the emulator method on 3 twin targets of quick-rigid (truths drawn by seed, scored at the end; ~90 runs a twin); rerun to resume, also on another machine
	scripts/carry_stores.sh docs/data/stores/rigid-twins runs/rigid-twins 10 -- \
	    $(PYTHON) benchmarks/rigid_twins.py --scenario quick-rigid --out runs/rigid-twins --twins 3 --jobs $(or $(JOBS),2)

peers-rigid:        ## after rigid-twins: the emulator and adaptive methods vs random search, CMA-ES, GrainLearning on rigid twin 1 (budget 85 = the emulator's cap; its runs read from the twin's store; needs .[bench]); rerun to resume
	scripts/carry_stores.sh docs/data/stores/rigid-twins runs/rigid-twins 10 -- \
	    $(PYTHON) benchmarks/peers.py --scenario quick-rigid --physical runs/rigid-twins/twin-1/physical.csv \
	    --store runs/rigid-twins/twin-1/cal/runs --seed-salt twin1 --budget 85 --repeats 1 --gl-repeats 1 \
	    --out runs/peers-rigid-twin1 --jobs $(or $(JOBS),2)

blind-twins-real:   ## the blind twin suite of the flexible diagnosis on LAMMPS (12 twins, two calibration spans; ~1200 runs, ~9 CPU-hours); rerun to resume, also on another machine
	scripts/carry_store.sh docs/data/stores/blind-real.tar.gz runs/blind-real-store 10 -- \
	    $(PYTHON) benchmarks/blind_twins.py --engine real --seed-set 3 --null 4 --single 4 --double 2 --unlisted 0 \
	    --withheld 2 --cal-spans 2 --store runs/blind-real-store --out runs/blind-real --jobs $(or $(JOBS),2)

calibrate-rigid-paper: ## the rigid calibration on the paper scenario paper-rigid-300 (days on 2 cores); rerun to resume
	$(BARLEYDEM) calibrate rigid --scenario paper-rigid-300 --campaign campaigns/paper-rigid-300 $(if $(JOBS),--jobs $(JOBS))

# The two tiny real-engine calibrations (CI runs both): each starts a fresh campaign, runs the
# whole sequence and then checks its outcome (scripts/check_campaign.py): the status must be one
# of those its scenario file explains, and the record must be consistent.
TINY_RIGID = tests/data/scenarios/tiny-calibrate-rigid.toml
TINY_RIGID_EMULATOR = tests/data/scenarios/tiny-calibrate-rigid-emulator.toml
TINY_FLEXIBLE = tests/data/scenarios/tiny-calibrate-flexible.toml

calibrate-tiny: calibrate-tiny-rigid calibrate-tiny-flexible ## both tiny real-engine calibrations

calibrate-tiny-rigid: ## real LIGGGHTS, the emulator method: 12 stems, 2 factors, 26 short runs on 10 packings (2 waves + verification); a region and a verified point, or an empty region
	rm -rf campaigns/tiny-calibrate-rigid
	$(BARLEYDEM) calibrate rigid --method emulator --scenario $(TINY_RIGID_EMULATOR) --campaign campaigns/tiny-calibrate-rigid \
	    $(if $(JOBS),--jobs $(JOBS)); rc=$$?; \
	  $(PYTHON) scripts/check_campaign.py campaigns/tiny-calibrate-rigid --exit-code $$rc --engine liggghts \
	    --min-runs 16 --expect calibrated_equivalent --expect calibrated_consistent \
	    --expect not_equivalent --expect empty_region

calibrate-tiny-rigid-study: ## real LIGGGHTS, the study's sequence on the same scenario: 20+ short runs (4 pilot + 16 PB); stops (no significant effect) or calibrates
	rm -rf campaigns/tiny-calibrate-rigid-study
	$(BARLEYDEM) calibrate rigid --method study --scenario $(TINY_RIGID) --campaign campaigns/tiny-calibrate-rigid-study \
	    $(if $(JOBS),--jobs $(JOBS)); rc=$$?; \
	  $(PYTHON) scripts/check_campaign.py campaigns/tiny-calibrate-rigid-study --exit-code $$rc --engine liggghts \
	    --min-runs 16 --expect no_significant_effect --expect calibrated_equivalent --expect calibrated_consistent \
	    --expect not_equivalent --blocks

calibrate-tiny-flexible: ## real LAMMPS BPM: 20 mm stem, 4 factors, ~24 runs of a few seconds; must calibrate
	rm -rf campaigns/tiny-calibrate-flexible
	$(BARLEYDEM) calibrate flexible --scenario $(TINY_FLEXIBLE) --campaign campaigns/tiny-calibrate-flexible \
	    $(if $(JOBS),--jobs $(JOBS)); rc=$$?; \
	  $(PYTHON) scripts/check_campaign.py campaigns/tiny-calibrate-flexible --exit-code $$rc --engine lammps \
	    --min-runs 20 --expect calibrated_consistent --expect calibrated_equivalent

bend-speed-study:   ## quasi-static check: bend peak load vs indenter speed (halving), quick-flexible
	$(PYTHON) benchmarks/bend_speed_study.py --scenario quick-flexible --factors 2,1,0.5,0.25

diagnose-twin-tiny: ## real-engine twin on tiny-flexible: withhold a 1 mm sag, diagnose it (~40 short runs)
	$(BARLEYDEM) synth flexible --scenario tests/data/scenarios/tiny-flexible.toml --effect initial_bow=-1 \
	    --store campaigns/store --out campaigns/twin-tiny/bow.csv $(if $(JOBS),--jobs $(JOBS))
	$(BARLEYDEM) diagnose flexible --scenario tests/data/scenarios/tiny-flexible.toml --physical campaigns/twin-tiny/bow.csv \
	    --store campaigns/store --campaign campaigns/twin-tiny $(if $(JOBS),--jobs $(JOBS))
	$(PYTHON) -c "import json, sys; d = json.load(open('campaigns/twin-tiny/gap.json')); print(d['verdict']); \
	    print('runs', d['runs']['total'], 'wall s', d['wall_s']); sys.exit(0 if d['cause'] == 'initial_bow' else 1)"

TINY_DIAG_RIGID = tests/data/scenarios/tiny-diagnose-rigid.toml
diagnose-twin-tiny-rigid: ## real LIGGGHTS smoke of diagnose rigid: a 48-stem twin with cohesion 2e5 J/m3 withheld (~30 runs of ~30 s); checks the record, not the verdict (a tiny heap cannot tell cohesion: its column stands at the probe)
	$(BARLEYDEM) synth rigid --scenario $(TINY_DIAG_RIGID) --effect cohesion=2e5 --replicates 3 \
	    --store campaigns/store --out campaigns/twin-tiny-rigid/cohesion.csv $(if $(JOBS),--jobs $(JOBS))
	$(BARLEYDEM) diagnose rigid --scenario $(TINY_DIAG_RIGID) --physical campaigns/twin-tiny-rigid/cohesion.csv \
	    --candidates cohesion --store campaigns/store --campaign campaigns/twin-tiny-rigid $(if $(JOBS),--jobs $(JOBS))
	$(PYTHON) -c "import json, sys; d = json.load(open('campaigns/twin-tiny-rigid/gap.json')); print(d['verdict']); \
	    print('runs', d['runs']['total'], 'standing', d['standing_runs'], 'wall s', d['wall_s']); \
	    ok = d['test'] == 'repose' and d['runs']['total'] > 0 and d['cause'] in (None, 'cohesion') and \
	    all(c.get('score') is not None or c.get('note') for c in d['candidates']) and len(d['observables']) > 0; \
	    sys.exit(0 if ok else 1)"

diagnose-twins:     ## the flexible twin study on diagnose-flexible (one twin per candidate + a null twin)
	$(PYTHON) benchmarks/gap_twins.py --scenario diagnose-flexible --out campaigns/twins \
	    --condition span_mm=30 --condition span_mm=22 --condition span_mm=34 --jobs $(or $(JOBS),2)

diagnose-twins-rigid: ## the rigid twin study on quick-rigid: cohesion 6e4 J/m3, curvature 18 1/m, null (~120 runs of ~3 CPU-min with the 1 MPa stems: ~6 CPU-hours); rerun to resume, also on another machine
	scripts/carry_store.sh docs/data/stores/twins-rigid.tar.gz campaigns/twins-rigid/store 10 -- \
	    $(PYTHON) benchmarks/gap_twins.py --test rigid --scenario quick-rigid --out campaigns/twins-rigid \
	    --store campaigns/twins-rigid/store --jobs $(or $(JOBS),2)

diagnose-study:     ## the diagnosis on the study's published physical data (quick-flexible, 40 mm span)
	$(BARLEYDEM) diagnose flexible --scenario quick-flexible --physical barleydem/data/study_physical.csv \
	    --store campaigns/store --campaign campaigns/diagnose-study $(if $(JOBS),--jobs $(JOBS))

diagnose-study-rigid: ## the study's own SIMULATED angles as the data of diagnose rigid (sim to sim, nothing calibrated; candidates the fidelity variants' rolling_arm and shear_modulus): 72 surrogate runs of quick-rigid (~2.5 CPU-h from an empty store, none with STORE= the unpacked docs/data/stores/repose-variants.tar.gz)
	$(BARLEYDEM) diagnose rigid --scenario quick-rigid --physical barleydem/data/study_repose_sim.csv --calibrate none \
	    --candidates rolling_arm,shear_modulus --seeds 8 --first-seed 3001 --store $(or $(STORE),campaigns/store) \
	    --campaign campaigns/diagnose-study-rigid $(if $(JOBS),--jobs $(JOBS))
