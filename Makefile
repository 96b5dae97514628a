# Every target bootstraps .venv itself, so a fresh clone needs nothing but `make demo` or `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out
# MAVProxy without its declared dependencies (vtk, opencv, wxPython: ~850 MB for the map and console
# the tests never open); what the console-less MAVProxy imports, pymavlink and pyserial, is in [test].
MAVPROXY ?= mavproxy>=1.8.70,<2
# `make examples` options: EXAMPLES="takeoff_and_land mission" (default: all flight examples),
# AUTOPILOT=serve|px4 (px4: the real PX4 SITL SIH in ../shared/px4-sitl or $$ARQ_PX4_DIR).
EXAMPLES ?=
AUTOPILOT ?= serve

.PHONY: demo test faults bench validate examples extra-venvs firmware clean

$(STAMP): pyproject.toml
	@echo "== make: creating $(VENV): the simulator, the companion and the test tools ($(PY) -m pip install -e '.[test]')."
	@echo "== make: a first run downloads ~310 MB and installs ~1.2 GB (measured: about 1 min on a fast link); later runs reuse $(VENV)."
	@t0=$$(date +%s); \
	$(PY) -m venv $(VENV) && \
	$(VPY) -m pip install --upgrade pip && \
	$(VPY) -m pip install -e '.[test]' && \
	$(VPY) -m pip install --no-deps '$(MAVPROXY)' && \
	echo "== make: $(VENV) ready in $$(( $$(date +%s) - t0 )) s"
	touch $(STAMP)

# The companion-only install (what the Odroid gets) and mavsdk 3.x for MAVSDK-Python's own examples;
# the tests build them on first use too (tests/extra_venvs.py), here they show their progress.
extra-venvs: $(STAMP)
	@echo "== make: the extra venvs (first run only: the companion-only install ~70 MB download / 350 MB, ~30 s; mavsdk 3.x ~100 MB, ~40 s)"
	$(VPY) tests/extra_venvs.py companion
	$(VPY) tests/extra_venvs.py mavsdk3

demo: $(STAMP)
	$(VPY) -m arq_experiments.demo --out $(OUT)/demo

test: $(STAMP) extra-venvs
	$(VPY) -m pytest -q

examples: $(STAMP)
	$(VPY) tests/extra_venvs.py mavsdk3
	$(VPY) tests/examples/mavsdk_examples.py --autopilot $(AUTOPILOT) $(EXAMPLES)

# The long fault suite (issue 12): 10 wall missions per corruption rate through a corrupting Hall line,
# the stuck-on-the-wall landing, with the figures printed (~5 min).
faults: $(STAMP)
	ARQ_FAULTS=1 $(VPY) -m pytest -q -s tests/integration/test_hall_faults.py

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

validate: $(STAMP)
	$(VENV)/bin/arq-sim validate --plots $(OUT)/validation

# the Section V-B matrix and Table IV on real PX4 SITL (ARQ_PX4_DIR or PX4=DIR; 140 trials; the one full run, at
# load 4-15 and before the lockstep speed-up of docs/px4.md s.6a, took ~49 min of trial time; resumable:
# docs/figures/px4/px4_matrix_companion.json); not part of `make test`
PX4_TRIALS ?= 10
.PHONY: px4-matrix
px4-matrix: $(STAMP)
	$(VPY) benchmarks/px4_matrix.py --trials $(PX4_TRIALS) --route companion --free-flight $(if $(PX4),--px4 $(PX4))

# collision envelope maps (docs/figures/envelope; ~10 min here, not part of `make test`)
.PHONY: envelope
envelope: $(STAMP)
	$(VPY) -m arq_experiments.grid envelope --out docs/figures/envelope --workers 2

# the Section V-B matrix on the emulated autopilot (docs/results.md "Collisions (Section V-B)": 14 cells x 10 seeds,
# ~12 min here, one core) and the wall-friction study ("Sensitivity to the wall's friction law", ~5 min)
.PHONY: collision-matrix friction-matrix
collision-matrix: $(STAMP)
	$(VPY) -m arq_experiments.collision docs/figures/experiments $(or $(SEEDS),10)
	$(VPY) -m arq_experiments.collision table docs/figures/experiments/collision_matrix.json
friction-matrix: $(STAMP)
	$(VPY) -m arq_experiments.collision friction docs/figures/experiments $(or $(SEEDS),10)

# consecutive collisions in one flight (docs/results.md "Consecutive collisions"; ~12 min here, one core)
.PHONY: consecutive
consecutive: $(STAMP)
	$(VPY) -m arq_experiments.collision consecutive docs/figures/experiments/consecutive $(or $(SEEDS),3)

# collision sweeps (docs/sweeps.md): the design study of the arm's spring and damper (docs/design-study.md;
# ~25 min here with 2 workers, resumable: run it again after an interruption) and a 1,000-trial sweep
.PHONY: design-study sweep-1000
design-study: $(STAMP)
	$(VPY) -m arq_experiments.sweep_design --out $(OUT)/design-study --figures docs/figures/design-study

sweep-1000: $(STAMP)
	$(VENV)/bin/arq-sim sweep benchmarks/sweep_1000.toml --out $(OUT)/sweep-1000
	$(VENV)/bin/arq-sim sweep-report $(OUT)/sweep-1000 --plots $(OUT)/sweep-1000/report

# issue-10 ablation: which switch moves which Section V-B cell (docs/results.md; the documented table is SEEDS=5,
# the default: 500 trials, 59 min of trial time summed, ~30 min with 2 workers here; resumable; companion_on_mocap rows:
# docs/figures/ablation-companion-state), and its physics rows on real PX4 (px4-ablation: 3 cells x 2 rows x 6 seeds)
.PHONY: ablation estimator-fidelity px4-ablation
ablation: $(STAMP)
	$(VPY) -m arq_experiments.ablation run --out docs/figures/ablation --workers 2 --seeds $(or $(SEEDS),5)
px4-ablation: $(STAMP)
	$(VPY) benchmarks/px4_ablation.py --rows physics --seeds $(or $(SEEDS),6) $(if $(PX4),--px4 $(PX4))

# the emulator's two estimators against the real-PX4 measurements of docs/px4.md (~16 trials + hover + step)
estimator-fidelity: $(STAMP)
	$(VPY) -m arq_experiments.ablation fidelity --out docs/figures/ablation --workers 2

firmware:
	$(MAKE) -C firmware/arduino_hall

clean:
	rm -rf $(VENV) .venv-companion .venv-mavsdk3 $(OUT) .pytest_cache
