# The benchmark of issue 6 (bench/REPORT.md, bench/speed_vs_error.png). Run on a quiet machine.
PYTHON ?= .venv/bin/python

.PHONY: bench bench-quick

bench:
	$(PYTHON) bench/run_bench.py

bench-quick:
	$(PYTHON) bench/run_bench.py --quick
