# Every target bootstraps .venv itself, so a fresh clone needs nothing but `make demo` or `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: demo test bench validate firmware clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(VPY) -m arq_experiments.demo --out $(OUT)/demo

test: $(STAMP)
	$(VPY) -m pytest -q

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

validate: $(STAMP)
	$(VENV)/bin/arq-sim validate --plots $(OUT)/validation

# collision envelope maps (docs/figures/envelope; ~10 min here, not part of `make test`)
.PHONY: envelope
envelope: $(STAMP)
	$(VPY) -m arq_experiments.grid envelope --out docs/figures/envelope --workers 2

firmware:
	$(MAKE) -C firmware/arduino_hall

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
