"""Length units an export scales to metres (the task file's ``"units"``, ``--units``)."""

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
