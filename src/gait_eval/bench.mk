# `make bench`: the benchmark's own venv, .bench-venv, for MediaPipe Pose (mediapipe 0.10.21
# needs numpy<2, .venv has numpy 2) and matplotlib (the plots). Included from the Makefile.
# It adds .bench-venv to the prerequisites of `bench` and a `bench-quick` target. Idempotent: pip runs
# again only when src/gait_eval/bench-requirements.txt changes (or the venv was removed: `make distclean-bench`).
BENCH_VENV := .bench-venv
BENCH_STAMP := $(BENCH_VENV)/.deps-installed

.PHONY: bench-venv bench-quick distclean-bench

bench-venv: $(BENCH_STAMP)

$(BENCH_STAMP): src/gait_eval/bench-requirements.txt
	@test -n "$(PYTHON)" || { echo "python3 (3.11) is required"; exit 1; }
	@if [ ! -x $(BENCH_VENV)/bin/python ]; then $(PYTHON) -m venv $(BENCH_VENV) || { \
	  echo "could not create a venv: on Debian, apt-get install python3-venv"; exit 1; }; fi
	$(BENCH_VENV)/bin/python -m pip install --disable-pip-version-check -q -r src/gait_eval/bench-requirements.txt
	@touch $@

bench: $(BENCH_STAMP)

bench-quick: setup $(BENCH_STAMP)
	$(RUN) python -m gait_eval.bench --quick

distclean-bench:
	rm -rf $(BENCH_VENV)

# `make bench-fitting`: joint RMSE / IoU / factors / CPU on independent ground truth (mocap_renders, DeepMimic
# drawn by gait_sim.capsule_render), the prior at the true phase and at the fitter's own phase (--prior-only)
# beside tuned offline / live and per-frame -> docs/fitting.md, docs/bench/fitting_*.png
.PHONY: bench-fitting
bench-fitting: setup
	$(RUN) python -m gait_eval.bench_fitting

# `make bench-segmentation`: key-frame F1 and RQI of the CASIA-B 001 walks imported with a brightened, darkened or
# colour-shifted background clip and with none, against the unperturbed import; DAVIS lucia mask IoU
# -> docs/segmentation.md
.PHONY: bench-segmentation
bench-segmentation: setup
	$(RUN) python -m gait_eval.bench_segmentation
