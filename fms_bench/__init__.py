"""fms_bench: the benchmark runner and its command line (``fms-bench``).

It sits above the model and the deciders: it builds dispatchers from the registry, runs the
plant, and writes each run's files. Reports read only those files.
"""

import os

# One BLAS thread in every process the command line starts, unless the user chose otherwise.
# numpy's OpenBLAS starts a thread per core when it loads, and between calls those threads
# wait by yielding in a loop; with the sweep's workers busy on every core they take time
# slices from them: a default `fms-bench suite` on 2 cores ran in 3 min 43 s with one BLAS
# thread, against 4 min 56 s without (the same leaderboard; docs/cli.md). Nothing here
# multiplies matrices large enough to gain from more threads. OpenBLAS reads the setting when
# numpy first loads, so it comes before any import; worker processes inherit it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
