"""The paper's testbeds other than the manufacturing plant (which is ``fms``).

Each module is a domain alone: its dynamics, no learner and no drawing. ``trash``: the
two-robot trash collection task of Section 4.1.
"""
