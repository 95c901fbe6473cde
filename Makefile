# The two commands of the README:  make lab  (open the workbook)   make test  (run every test)
VENV ?= .venv
PY := $(VENV)/bin/python
# Tests: unit tests + every notebook under nbval (strict: every output compared, except cells marked
# NBVAL_IGNORE_OUTPUT and stderr, see conftest.py at the top), two workers.
PYTEST_ARGS ?= -n 2 --dist loadfile

.PHONY: setup lab dashboard test notebooks student doctor clean-cache
setup:
	@bash scripts/bootstrap.sh

# Bound to 127.0.0.1 only; --allow-root only when run as root (containers, CI-like machines)
lab: setup
	$(VENV)/bin/jupyter trust notebooks/*.ipynb  # the committed outputs (3-D views, HTML) show before a run
	$(VENV)/bin/jupyter lab --ServerApp.ip=127.0.0.1 --ServerApp.root_dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root,)

# The instructor's page (notebooks/dashboard.ipynb) served by Voila on 127.0.0.1; a port in use -> the next free
# one (Voila says which in its "Voila is running at" line).
dashboard: setup
	$(VENV)/bin/voila notebooks/dashboard.ipynb --no-browser --Voila.ip=127.0.0.1 --port=8866 --show_tracebacks=False

test: setup
	$(PY) -m pytest tests notebooks --nbval --nbval-current-env --nbval-sanitize-with nbval_sanitize.cfg --nbval-cell-timeout=600 $(PYTEST_ARGS)

# Re-execute every notebook in place (what you commit; CI repeats this run under nbval), and record the kind of
# CPU the outputs were made on (cells marked "# OUTPUT_DEPENDS_ON_CPU" are compared only on that kind).
notebooks: setup
	cd notebooks && for nb in [0-9]*.ipynb dashboard.ipynb; do echo "== $$nb"; ../$(VENV)/bin/jupyter nbconvert --to notebook --execute --inplace --ExecutePreprocessor.timeout=600 "$$nb" || exit 1; ../$(PY) ../scripts/stamp_notebooks.py "$$nb" || exit 1; done

# The student edition: solutions (nbgrader markers) replaced by nbgrader's stub, outputs cleared.
student: setup
	$(PY) scripts/make_student.py

doctor: setup
	$(PY) -m cgm_lite doctor
