# Two entry points on a fresh machine: `make demo` and `make test`.
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
DEMO := demo_out
STAMP := $(VENV)/.installed

.PHONY: demo test lint format clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU build of torch lies on this machine's disk; a bare `torch` would fetch a CUDA build.
	$(PY) -m pip install -q "torch==2.13.0"
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	rm -rf $(DEMO)
	$(BIN)/generate_dataset --rooms 2 --subjects 4 --duration 5 --radar lowres --out $(DEMO)/corpus
	$(BIN)/validate_dataset $(DEMO)/corpus
	$(BIN)/train --method inpaint_tgul --data $(DEMO)/corpus --out $(DEMO)/runs/inpaint_tgul \
		--epochs 3 --batch-size 3 --stride 25 --width 8
	$(BIN)/train --task pose --init $(DEMO)/runs/inpaint_tgul/last.pt --setting fixed \
		--data $(DEMO)/corpus --out $(DEMO)/runs/pose_fixed --epochs 6 --batch-size 3 --stride 25
	$(BIN)/evaluate --task pose --checkpoint $(DEMO)/runs/pose_fixed/last.pt \
		--data $(DEMO)/corpus --split test --out $(DEMO)/pose_eval.json
	$(BIN)/preview $(DEMO)/corpus --sequence s000_r00_00 --out $(DEMO)/s000_r00_00.mcap \
		--png $(DEMO)/s000_r00_00.png
	@echo
	@echo "corpus:      $(DEMO)/corpus (manifest.json, sequences/, splits/)"
	@echo "pretraining: $(DEMO)/runs/inpaint_tgul (last.pt, metrics.json, log.jsonl)"
	@echo "pose task:   $(DEMO)/runs/pose_fixed, evaluation $(DEMO)/pose_eval.json"
	@echo "preview:     $(DEMO)/s000_r00_00.mcap (open in Foxglove), $(DEMO)/s000_r00_00.png"

test: $(STAMP)
	$(BIN)/ruff check rfworld tests benchmarks
	$(BIN)/ruff format --check rfworld tests benchmarks
	$(PY) -m pytest -n auto  # one worker per core (pytest-xdist)

format: $(STAMP)
	$(BIN)/ruff check --fix rfworld tests benchmarks
	$(BIN)/ruff format rfworld tests benchmarks

clean:
	rm -rf $(DEMO) .pytest_cache .ruff_cache
