# seex — all set-up lives here; every target is idempotent and quick when already done.
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
GL_PKGS := libegl1 libgl1 libgles2 libgl1-mesa-dri libosmesa6

.PHONY: setup gl test test-fast demo lint bench clean

setup: gl $(STAMP)

# Debian GL libraries for headless MuJoCo (EGL first, OSMesa as fallback).
gl:
	@missing=""; for p in $(GL_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing GL libraries for headless MuJoCo:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else \
	    echo "missing GL libraries for headless MuJoCo. Run: sudo apt-get update && sudo apt-get install -y$$missing"; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $(STAMP)

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

demo: setup
	$(BIN)/seex demo

lint: setup
	$(BIN)/ruff check seex tests bench

clean:
	rm -rf $(VENV) .pytest_cache
