# `make bench` (issue #5): the benchmark's own venv, .bench-venv, for MediaPipe Pose (mediapipe 0.10.21
# needs numpy<2, .venv has numpy 2) and matplotlib (the plots). Include it from the Makefile:
#     include tools/bench.mk
# It adds .bench-venv to the prerequisites of `bench` and a `bench-quick` target. Idempotent: pip runs
# again only when tools/bench-requirements.txt changes (or the venv was removed: `make distclean-bench`).
BENCH_VENV := .bench-venv
BENCH_STAMP := $(BENCH_VENV)/.deps-installed

.PHONY: bench-venv bench-quick distclean-bench

bench-venv: $(BENCH_STAMP)

$(BENCH_STAMP): tools/bench-requirements.txt
	@test -n "$(PYTHON)" || { echo "python3 (3.11) is required"; exit 1; }
	@if [ ! -x $(BENCH_VENV)/bin/python ]; then $(PYTHON) -m venv $(BENCH_VENV) || { \
	  echo "could not create a venv: on Debian, apt-get install python3-venv"; exit 1; }; fi
	$(BENCH_VENV)/bin/python -m pip install --disable-pip-version-check -q -r tools/bench-requirements.txt
	@touch $@

bench: $(BENCH_STAMP)

bench-quick: setup $(BENCH_STAMP)
	$(RUN) python -m gait_bringup.bench --quick

distclean-bench:
	rm -rf $(BENCH_VENV)

# `make bench-fitting` (issue #4 item 8): joint RMSE / IoU / CPU of key-frame tuning, per-frame mode and the
# untuned prior on rendered DeepMimic and synthetic walks (+ CASIA IoU) -> docs/fitting.md, docs/bench/fitting_*.png
.PHONY: bench-fitting
bench-fitting: setup
	$(RUN) python -m gait_fitter.bench_fitting
