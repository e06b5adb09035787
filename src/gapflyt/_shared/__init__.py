"""Helpers every layer uses: input validation, image statistics, image files, JSON, progress."""
