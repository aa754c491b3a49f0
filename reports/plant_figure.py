"""The plant drawing, under the report's name: see :mod:`fms.drawing`.

The drawing lives in ``fms`` because the environments' ``render()`` uses it too and ``fms``
never imports ``reports``; this module keeps ``reports.plant_figure.draw_plant`` working.
"""

from fms.drawing import (
    HEAT_DECADES,
    MACHINE_COLOUR,
    PATH_COLOUR,
    draw_plant,
    heat_colorbar,
    heat_norm,
    machine_centres,
    plant_boxes,
)

__all__ = [
    "HEAT_DECADES",
    "MACHINE_COLOUR",
    "PATH_COLOUR",
    "draw_plant",
    "heat_colorbar",
    "heat_norm",
    "machine_centres",
    "plant_boxes",
]
