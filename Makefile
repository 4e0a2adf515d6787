# The two commands of the README. Both create .venv and install on first use.
.PHONY: setup test reproduce demo lint bench docs

setup:
	@bash scripts/setup.sh

test: setup   # one worker per core (at most 4); a file's tests stay on one worker
	.venv/bin/python -m pytest -n auto --maxprocesses 4 --dist loadfile

reproduce: setup
	.venv/bin/torchrc reproduce $(ARGS)

demo: setup
	.venv/bin/torchrc demo $(ARGS)

lint: setup
	.venv/bin/ruff check torchrc baselines scripts tests

bench: setup
	.venv/bin/python scripts/bench.py

docs: setup
	.venv/bin/python -m pytest -q tests/test_api_docs.py  # a public name without a docstring fails
	.venv/bin/mkdocs build --strict --site-dir site
