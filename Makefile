# teleservo: `make serve` installs into .venv and starts the workstation; `make test` installs and runs every test.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: serve test sysdeps install bench cameras lint clean

# Mesa's EGL and llvmpipe for offscreen rendering on a machine with no GPU or screen, and Chromium for
# the browser test (Debian packages).
sysdeps:
	@if ! ldconfig -p | grep -q libEGL_mesa || ! command -v chromium >/dev/null; then \
		if [ "$$(id -u)" = 0 ]; then apt-get update && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libglib2.0-0 chromium; \
		else echo "install: sudo apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 chromium"; exit 1; fi; \
	fi

$(STAMP): pyproject.toml
	$(MAKE) sysdeps
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[test,cluster]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(BIN)/teleservo serve

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/teleservo bench --json bench.json

cameras: $(STAMP)
	$(BIN)/teleservo cameras --out out/cameras --believed-seed 1

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
