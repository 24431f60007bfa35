# skyaware-sched: the two commands of the README are `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test app install clean browser

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/skyaware-sched demo

# Debian's headless Chromium for the app's end-to-end test (a no-op when installed)
browser:
	./scripts/install_browser.sh

test: $(STAMP) browser
	$(BIN)/python -m pytest -n 2 -q

app: $(STAMP)
	$(BIN)/streamlit run app/streamlit_app.py --server.port 8501 --server.headless true

clean:
	rm -rf $(VENV) build *.egg-info
