# rsmp-jax. `make demo` sets everything up and runs the main job on a small default; `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
RSMP   := $(VENV)/bin/rsmp
CONFIG ?= experiments/cpu.py:m5
RUN    ?= runs/$(PROTOCOL)-$(word 2,$(subst :, ,$(CONFIG)))
SPLIT  ?= test
SHIPPED := rsmp_jax/pretrained

.PHONY: setup demo test train eval nav objectnav bench clean-demo

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

# The main job on a small default: simulate -> build maps -> train a small RSMPNet -> evaluate -> figures,
# then the shipped model (rsmp_jax/pretrained/, trained on the cpu protocol) beside the demo model in one PNG.
# It starts from an empty data/demo each time. Measured after the install: 4 min 24 s on 2 cores at load 3-6
# (issue 34); 48 min pinned to one core at load 13-16 (2026-12-23): compiling dominates and slows with the load.
demo: setup
	rm -rf data/demo
	$(RSMP) simulate --split train --episodes 4 --out data/demo/episodes --preview data/demo/preview.png
	$(RSMP) build-dataset --protocol smoke --out data/demo/maps
	$(RSMP) train --config experiments/demo.py:m5 --run-dir data/demo/run-m5
	$(RSMP) eval --run-dir data/demo/run-m5 --split test
	$(RSMP) predict --run-dir data/demo/run-m5 data/demo/maps/test/shard-00000.npz
	@if [ -f $(SHIPPED)/model.npz ]; then \
	  $(RSMP) predict --beside data/demo/run-m5 data/demo/maps/test/shard-00000.npz --out data/demo/shipped-vs-demo.png; \
	else echo "make demo: no shipped model is installed yet ($(SHIPPED)/README.md), so only the demo model's prediction above"; fi

test: setup
	$(PY) -m pytest

# train/eval/ablation/tables (docs/training.md): PROTOCOL is the config file's name (cpu, smoke, paper).
# The campaign runs in parts: `make ablation SEEDS=0,1,2 VARIANTS=m0,m5`; each finished run's record goes
# to RECORDS (committed), and `make tables` rebuilds the tables from RECORDS alone.
PROTOCOL ?= $(basename $(notdir $(firstword $(subst :, ,$(CONFIG)))))
RUNS     ?= runs
RECORDS  ?= experiments/results/runs
SEEDS    ?= 0
VARIANTS ?=
.PHONY: ablation tables figures ship

# each first builds the dataset its config reads unless that is built (`rsmp build-dataset --for`: data/maps/<dataset>)
train: setup
	$(RSMP) build-dataset --for $(CONFIG) --workers 2
	$(RSMP) train --config $(CONFIG) --run-dir $(RUN)

eval: setup
	$(RSMP) eval --run-dir $(RUN) --split $(SPLIT)

ablation: setup
	$(RSMP) build-dataset --for experiments/$(PROTOCOL).py --workers 2
	$(RSMP) ablation --protocol $(PROTOCOL) --runs $(RUNS) --records $(RECORDS) --seeds $(SEEDS) --variants "$(VARIANTS)"

# then the cross-protocol summary: experiments/results/summary.md and README.md's copy of it, and the
# control benchmark's table (experiments/results/control/control.md, docs/control.md)
tables: setup
	$(RSMP) tables --protocol $(PROTOCOL) --runs $(RECORDS)
	$(RSMP) summary --runs $(RECORDS) --readme README.md
	$(RSMP) relation-audit table --records $(RECORDS) --docs docs/models.md
	$(RSMP) budget --runs $(RECORDS)
	$(RSMP) control table --runs $(RECORDS)

# Figs. 8-9 need the run directories with checkpoints (RUNS), then the tables link them.
figures: setup
	$(RSMP) figures --protocol $(PROTOCOL) --runs $(RUNS)
	$(RSMP) tables --protocol $(PROTOCOL) --runs $(RECORDS)

# Install a finished, test-evaluated run as the shipped model: make ship RUN=runs/cpu-m5-s0
ship: setup
	$(RSMP) ship --run-dir $(RUN)

nav: setup
	$(RSMP) nav all

# Object-goal navigation with predicted maps (docs/objectnav.md) on a small default: 6 val episodes x
# (no prediction, the shipped model, the oracle), then its tables and figures in data/objectnav/small/report.
# Resumes where a killed run stopped. OBJECTNAV=val or test for the full splits (minutes -> hours).
OBJECTNAV ?= small
objectnav: setup
	$(RSMP) objectnav run --config experiments/objectnav.py:$(OBJECTNAV) --out data/objectnav/$(OBJECTNAV)
	$(RSMP) objectnav report --out data/objectnav/$(OBJECTNAV)

bench: setup
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean-demo:
	rm -rf data/demo
