# The two commands of the README: `make repro` and `make test`. Everything else is a helper.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: repro test test-under-load lint venv bench clean-venv builder
# what the package stage (the runtime image) needs where no docker daemon answers
BUILDER_TOOLS := buildah podman runc debootstrap

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip==25.3"
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[pipeline,runtime,dev,ros2]"
	@touch $(STAMP)

venv: $(STAMP)

# The package stage builds an image: docker (its daemon answering), podman or buildah. None working:
# installed here when this is root with apt, else a clear message and no hour of training first.
builder: $(STAMP)
	@if $(BIN)/python -m gazemimic.packaging.builders; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "make: installing an image builder: apt-get install -y $(BUILDER_TOOLS)"; \
	  apt-get install -y $(BUILDER_TOOLS) || { apt-get update && apt-get install -y $(BUILDER_TOOLS); }; \
	  $(BIN)/python -m gazemimic.packaging.builders; \
	else \
	  echo "make repro: the package stage needs an image builder: start the docker daemon, or install podman or buildah" \
	       "(Debian/Ubuntu: sudo apt-get install -y $(BUILDER_TOOLS))" >&2; \
	  exit 1; \
	fi

repro: $(STAMP) builder
	@test -d .dvc || $(BIN)/dvc init
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro

# Three pytest-xdist workers on two cores: part of the suite waits on the clock (README). TEST_WORKERS=1 runs
# one. Each test module, and the modules that build images, stay on one worker, the slow ones first
# (tests/conftest.py); the 25 slowest tests are listed at the end.
TEST_WORKERS ?= 3
test: $(STAMP) lint
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

# the suite with two CPU burners beside it: no test may depend on the machine's speed or load
test-under-load:
	scripts/test-under-load

# ruff's rules and format and mypy's types (pyproject.toml [tool.ruff], [tool.mypy]) over everything
# the tests cover
lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench
	$(BIN)/mypy

bench: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python bench/ingest.py

clean-venv:
	rm -rf $(VENV)
