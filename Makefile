# The two commands a user needs: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export TOPVIEW_MODELS ?= $(abspath ../shared/models)

.PHONY: demo test install clean eval bench

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first and pinned: a CPU build lies on disk; unpinned it would pull a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -r requirements.lock
	# trackeval 1.3.0 declares the GUI opencv-python, which it never imports for MOT metrics: skip its deps.
	$(BIN)/pip install --quiet --no-deps trackeval==1.3.0
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m topview.demo --out demo_out

test: $(STAMP)
	$(BIN)/python -m pytest -q

eval: $(STAMP)
	$(BIN)/python pipelines/evaluate_tracking.py
	$(BIN)/python pipelines/evaluate_vp.py
	$(BIN)/python pipelines/evaluate_geometry.py
	$(BIN)/python pipelines/evaluate_stationary.py
	$(BIN)/python pipelines/evaluate_walking.py
	$(BIN)/python pipelines/evaluate_still_counts.py
	$(BIN)/python pipelines/evaluate_people.py
	$(BIN)/python pipelines/evaluate_heading.py
	$(BIN)/python pipelines/evaluate_size_agreement.py
	$(BIN)/python pipelines/evaluate_still_pooling.py
	$(BIN)/python pipelines/evaluate_counts.py

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_pipeline.py

clean:
	rm -rf $(VENV) demo_out
