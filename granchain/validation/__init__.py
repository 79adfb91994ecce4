"""Measured data against the model (docs/validation.md): the data format and its loader
(``data``), the model against the data from a store's histories (``compare``), and the
calibration of the constants no measurement fixes (``calibrate``)."""
