"""Counting a Python process's machine instructions under valgrind's callgrind.

The benchmarks' ratios read clocks, and on a shared 2-core host the speed of the machine
itself moves by up to a factor of two from one second to the next; an instruction count does
not move. ``python -m fms.envs.bench --instructions`` and ``fms-bench bench --instructions``
count with this (docs/cli.md, "bench"). Instructions are not time (a loop that misses the
cache costs more time per instruction); what users wait on is time, and a count tells apart a
change's effect from the machine's moods.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

VALGRIND_MISSING = (
    "--instructions counts instructions under valgrind (callgrind), which is not on PATH: "
    "install it (Debian: apt-get install valgrind)"
)


BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The environment of a counted process: one thread in whichever BLAS numpy was built with."""


def available() -> bool:
    """Whether valgrind is on PATH."""
    return shutil.which("valgrind") is not None


def counted(module: str, arguments: list[str]) -> tuple[int, str]:
    """Run ``python -m module arguments`` under callgrind: (instructions, its standard output).

    The process runs with ``PYTHONHASHSEED=0``, so that string hashing, and with it the
    collector's timing, is the same every time, and with one BLAS thread
    (``BLAS_THREADS``): numpy's OpenBLAS otherwise starts threads at import that spin for
    as long as the scheduler lets them, and their instructions made a count move by 2 % from
    one run of the same code to the next (0.001 % with one thread).

    Raises:
        RuntimeError: the process failed, with the end of what valgrind printed.
    """
    command = [
        "valgrind",
        "--tool=callgrind",
        "--callgrind-out-file=/dev/null",
        sys.executable,
        "-m",
        module,
        *arguments,
    ]
    environment = {**os.environ, "PYTHONHASHSEED": "0", **BLAS_THREADS}
    done = subprocess.run(command, capture_output=True, text=True, env=environment, check=False)
    collected = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if done.returncode != 0 or collected is None:
        raise RuntimeError(
            f"counting instructions failed ({module} {' '.join(arguments)}): "
            f"exit {done.returncode}\n" + done.stderr[-2000:]
        )
    return int(collected.group(1)), done.stdout
