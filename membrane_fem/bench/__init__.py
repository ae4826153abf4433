"""Benchmark and measurement drivers behind the scripts in scripts/ (``bench_*.py``,
``linear_rates.py``, ``work_precision.py``, ``stress.py``, ``bad_inputs.py``, ...): each module
runs its cases and writes the tables the script names; the scripts only parse their flags."""
