"""Helpers every layer uses.

``validation``  checks that turn bad input into :class:`~gapflyt.errors.InvalidInputError`
``imaging``     pixel grids and subsampled image statistics
``imagefiles``  reading images and writing mask PNGs
``jsonio``      NumPy-aware JSON, written atomically
``formatting``  numbers as table text ("–" for missing values)
"""
