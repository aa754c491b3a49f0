"""``python -m fms_bench.cli``: the ``fms-bench`` command without its console script."""

from __future__ import annotations

import sys

from fms_bench.cli import main

sys.exit(main())
