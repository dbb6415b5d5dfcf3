# qagen — see README.md. Every target is a thin call of the library.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
EXTRAS ?= dev,train,score,audit,stats,loaders,ray,thor
BUILD ?= build
# The newest release: `make release` writes it, and stats/audit/show/train-smoke read it. An older
# one (releases/v1) stays as committed; it is remade by checking out its commit (README, "Releases").
RELEASE ?= releases/v7
# The release the new one's card compares with (previous.json: its summary, and the rows of it that
# the new object states would no longer ask). Making releases/v7: RELEASE=releases/v7 PREVIOUS=releases/v6.
PREVIOUS ?= releases/v6
SPLITS ?= train,valid_seen,valid_unseen
SEED ?= 0
MAX_PER_TYPE ?= 14
# ALFRED: $ALFRED_DATA if set, else ../shared/alfred when present (see `make data`).
ALFRED_DATA ?= $(shell [ -d ../shared/alfred ] && echo ../shared/alfred || echo data/alfred)
export ALFRED_DATA
# `make bench BASELINE=<git ref>`: that ref's code runs every stage beside this checkout's (an A/B).
BASELINE ?=
# make all's clock: each step notes when it starts in $(BUILD)/timings (under this run's id: make's
# pid and the second it started), and `all` prints each step's wall seconds at the end. Other goals
# note nothing.
MAKE_RUN := $(shell echo $$PPID-$$(date +%s))
CLOCK_CMD := python3 scripts/make_clock.py --file $(BUILD)/timings --run $(MAKE_RUN)
CLOCK := $(if $(filter all,$(or $(MAKECMDGOALS),all)),$(CLOCK_CMD),:)

.PHONY: all install data replay build validate release stats audit show train-smoke test test-all bench lint clean

all: install data replay build validate  ## install → replay → build → validate, end to end; then each step's time
	@$(CLOCK) report

$(VENV)/.installed: pyproject.toml
	@$(CLOCK) mark venv
	python3 -m venv $(VENV)
	@$(CLOCK) mark install
	$(PY) -m pip install -q --upgrade pip
	# torch==2.13.0 (pinned in the train extra) is the CPU build this machine keeps on disk.
	$(PY) -m pip install -q -e ".[$(EXTRAS)]"
	touch $@

install: $(VENV)/.installed

data: install  ## locate ALFRED json_2.1.0 (or fetch it when online)
	@$(CLOCK) mark data
	$(PY) -m qagen.sources.data_fetch "$(ALFRED_DATA)"

replay: data
	@$(CLOCK) mark replay
	$(VENV)/bin/replay --splits $(SPLITS) --out $(BUILD)/replay --alfred "$(ALFRED_DATA)"
	$(VENV)/bin/replay report $(BUILD)/replay

build: replay  ## the nine types, then the extended config into <corpus>/extended (named in its manifest)
	@$(CLOCK) mark build
	$(VENV)/bin/qagen build --alfred "$(ALFRED_DATA)" --replay $(BUILD)/replay --out $(BUILD)/corpus --force \
		--max-per-type $(MAX_PER_TYPE) --seed $(SEED)
	$(VENV)/bin/qagen build --config extended --replay $(BUILD)/replay --out $(BUILD)/corpus --force \
		--priors $(BUILD)/corpus/priors.json --seed $(SEED)

validate:
	@$(CLOCK) mark validate
	$(VENV)/bin/qagen validate $(BUILD)/corpus --alfred "$(ALFRED_DATA)" --replay $(BUILD)/replay

release: data  ## the only way a release is produced: data → replay → build (nine types + extended) → validate (+ fidelity, stats, holdout, previous, audit, card, checksums, README tables)
	@! grep -qs "  $(notdir $(RELEASE))/" $(dir $(RELEASE))SHA256SUMS || \
		{ echo "$(RELEASE) is a made release (SHA256SUMS records it): name a new RELEASE"; exit 1; }
	rm -rf $(BUILD)/release-replay $(RELEASE).tmp
	$(VENV)/bin/replay --splits train,valid_seen,valid_unseen --out $(BUILD)/release-replay --alfred "$(ALFRED_DATA)" --backend auto
	$(VENV)/bin/replay report $(BUILD)/release-replay --alfred "$(ALFRED_DATA)" > /dev/null
	$(VENV)/bin/qagen build --alfred "$(ALFRED_DATA)" --replay $(BUILD)/release-replay --out $(RELEASE).tmp \
		--max-per-type 14 --seed 0
	# the extended config: $(RELEASE).tmp/extended, a release-shaped folder the release's manifest names
	$(VENV)/bin/qagen build --config extended --alfred "$(ALFRED_DATA)" --replay $(BUILD)/release-replay \
		--out $(RELEASE).tmp --priors $(RELEASE).tmp/priors.json --seed 0
	$(VENV)/bin/qagen validate $(RELEASE).tmp --alfred "$(ALFRED_DATA)" --replay $(BUILD)/release-replay
	cp $(BUILD)/release-replay/report.json $(RELEASE).tmp/fidelity.json
	$(VENV)/bin/qagen stats $(RELEASE).tmp --out $(RELEASE).tmp  # the card's counts.png
	$(VENV)/bin/qagen holdout $(RELEASE).tmp --seed 0
	$(PY) -c "from qagen.evaluate.aliases import write_aliases; print('wrote', write_aliases('$(RELEASE).tmp'))"  # Table 2's type words
	$(VENV)/bin/qagen previous $(RELEASE).tmp --previous $(PREVIOUS) --replay $(BUILD)/release-replay
	$(VENV)/bin/qagen subset $(RELEASE).tmp --seed 0
	$(VENV)/bin/qagen croissant $(RELEASE).tmp
	$(VENV)/bin/qagen audit $(RELEASE).tmp --write-card
	$(VENV)/bin/qagen validate $(RELEASE).tmp
	rm -rf $(RELEASE) && mv $(RELEASE).tmp $(RELEASE)
	# Once made, its files are data: SHA256SUMS beside it records each (refused if already recorded).
	$(PY) -c "from qagen.plumbing.releases import record_sums; print('wrote', record_sums('$(RELEASE)'))"
	$(PY) scripts/readme_tables.py  # README.md's tables from the release's files
	$(PY) scripts/readme_tables.py --readme docs/replay-fidelity.md --root .

stats:  ## the release's counts (the figure into build/stats, never into a made release)
	$(VENV)/bin/qagen stats $(RELEASE) --out $(BUILD)/stats

audit:
	$(VENV)/bin/qagen audit $(RELEASE)

show: replay  ## build/show: an index and pages of 50 episodes of the release (open build/show/index.html)
	$(VENV)/bin/qagen show --sample 50 --seed $(SEED) --release $(RELEASE) --replay $(BUILD)/replay \
		--alfred "$(ALFRED_DATA)" --out $(BUILD)/show

train-smoke: replay  ## one short epoch of the tiny model on symbolic features (CPU)
	$(VENV)/bin/qagen train --release $(RELEASE) --replay $(BUILD)/replay --features symbolic --model tiny \
		--max-episodes 64 --epochs 1 --out $(BUILD)/train-smoke
	$(VENV)/bin/qagen eval $(BUILD)/train-smoke --out $(BUILD)/train-smoke/eval --max-episodes 16

test: install  ## the suite CI runs (real ALFRED data from ../shared/alfred for data tests)
	$(PY) -m pytest -q

bench: install  ## wall, CPU s and peak RSS per stage vs the json.load floor (train+valid); BASELINE=<ref>: A/B
	$(PY) benchmarks/run.py --alfred "$(ALFRED_DATA)" $(if $(BASELINE),--baseline "$(BASELINE)")

lint: install
	$(VENV)/bin/ruff check qagen replay tests benchmarks scripts

clean:
	rm -rf $(BUILD)
