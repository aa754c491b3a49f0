"""The testbeds' built-in scenario files (the plant's live in ``fms/data``)."""
