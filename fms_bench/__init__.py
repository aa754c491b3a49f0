"""fms_bench: the benchmark runner and its command line (``fms-bench``).

It sits above the model and the deciders: it builds dispatchers from the registry, runs the
plant, and writes each run's files. Reports read only those files.
"""
