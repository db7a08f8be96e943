# The two commands (see README): `make run` and `make test`. Both set up .venv first.
.PHONY: setup run test

setup:
	scripts/setup.sh

run: setup
	.venv/bin/lefo reproduce --quick --out results

test:
	scripts/setup.sh --browser
	.venv/bin/python -m pytest -n 2 -q
