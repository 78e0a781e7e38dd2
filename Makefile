# The whole set-up on a fresh machine with Python 3.11 and make.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test browser peers

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/python scripts/simulate_batting.py

# Headless Chromium for tests/test_replay_browser.py (Debian's packages),
# where this machine lets us install it; without it that test is skipped.
browser:
	-command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] \
	  && command -v apt-get >/dev/null && timeout 300 sh -c \
	  'apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver' >/dev/null; }

test: $(STAMP) browser
	$(VENV)/bin/python -m pytest

# The peer simulators of scripts/benchmark_peers.py, in an environment of
# their own: PyFlyt needs numpy < 2, this package numpy 2.
PEERS_VENV := .venv-peers
peers:
	test -x $(PEERS_VENV)/bin/python || $(PYTHON) -m venv $(PEERS_VENV)
	$(PEERS_VENV)/bin/python -m pip install --quiet rotorpy==3.0.0 PyFlyt==0.29.0
