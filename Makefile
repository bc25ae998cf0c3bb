# Two commands do all set-up on a fresh machine (Debian/Ubuntu, Python >= 3.10, no ROS):
#   make demo   - the whole closed loop over loopback DDS, recorded to demo.mcap, metrics printed
#   make test   - the test suite
# compileall: the package's own byte code once, for environments with PYTHONDONTWRITEBYTECODE
# (every node process would compile it again at start-up)
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_LOG_DIR ?= $(CURDIR)/.ros_log

.PHONY: demo test simulate bench bag clean

$(VENV)/.installed: setup.py setup.cfg package.xml
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -q && apt-get install -y -q python3-venv; \
	  else echo "python3-venv is missing: sudo apt-get install python3-venv" >&2; exit 1; fi; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[ros,test,mujoco,sweep]'
	@touch $@

demo: $(VENV)/.installed
	$(PY) -m compileall -q nhsmc_ros
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-42} $(VENV)/bin/nhsmc demo --duration 10 --out demo.mcap --overwrite

simulate: $(VENV)/.installed
	$(VENV)/bin/nhsmc simulate --plot figures.png

test: $(VENV)/.installed
	$(PY) -m compileall -q nhsmc_ros test/helpers
	$(PY) -m pytest -q -p no:cacheprovider test

bench: $(VENV)/.installed
	$(PY) benchmarks/bench_core.py
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-43} $(PY) benchmarks/bench_mcap.py

bag: $(VENV)/.installed
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-44} $(VENV)/bin/nhsmc demo --duration 10 --out bags/paper_demo.mcap --overwrite

clean:
	rm -rf $(VENV) .ros_log build install log
