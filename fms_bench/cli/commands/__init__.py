"""One module per ``fms-bench`` command, each with one ``command_<name>`` function.

A command function takes the parsed arguments (and, if its runs record it, the command line)
and returns the exit code; a user's mistake it raises as a
:class:`~user_errors.UserError`, which :func:`fms_bench.cli.main` prints as one line.
"""
