# The two commands: `make demo` (the main job) and `make test`. Each bootstraps a fresh
# machine (Debian's libllvm19, a virtualenv with torch 2.13.0 CPU, mitsuba, drjit, mujoco,
# colour-science, …) and does nothing the second time but run.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench references setup clean

demo: $(STAMP)
	$(PY) -m biolab demo -o out

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/run.py

references: $(STAMP)
	$(PY) tests/make_references.py

setup: $(STAMP)

# One stamp per input: a changed pyproject.toml reinstalls, nothing else does.
$(STAMP): pyproject.toml .ci/setup.sh
	bash .ci/setup.sh $(PYTHON) $(VENV)
	touch $@

clean:
	rm -rf $(VENV) out
