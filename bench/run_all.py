"""Run every benchmark script in bench/ (``make bench``)."""

import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the benchmark scripts import each other as plain modules

for script in ("bench_simulate.py", "bench_closed_loop.py", "bench_distributed.py", "bench_reduction.py", "bench_nmpc.py",
               "bench_tuning.py", "bench_studies.py", "bench_optimisers.py"):
    print(f"\n## {script}")
    runpy.run_path(str(HERE / script), run_name="__main__")
