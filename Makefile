# Set-up and entry points. `make demo` and `make test` each create .venv when missing,
# install the project with its extras and the system library open3d needs, then run.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint format sysdeps clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(MAKE) --no-print-directory sysdeps
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# open3d loads libusb-1.0 at import time; Debian ships it as libusb-1.0-0.
sysdeps:
	@if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
		echo "libusb-1.0 present"; \
	elif [ "$$(id -u)" = "0" ]; then \
		echo "installing libusb-1.0-0 (needed by open3d)"; \
		(apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || \
		 (apt-get update -qq && apt-get install -y -qq libusb-1.0-0)) || \
		{ echo "error: apt-get could not install libusb-1.0-0" >&2; exit 1; }; \
	else \
		echo "error: libusb-1.0.so.0 is missing and open3d needs it; run 'sudo apt-get install libusb-1.0-0' (Debian/Ubuntu) and retry" >&2; \
		exit 1; \
	fi

demo: $(STAMP)
	$(BIN)/chainscout demo --out demo-output

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

test: $(STAMP) lint
	$(BIN)/python -m pytest -n 2 -q

clean:
	rm -rf $(VENV) demo-output .pytest_cache
