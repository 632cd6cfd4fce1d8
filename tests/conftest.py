"""Pins the numerics before any test module imports torch or NumPy (as every entry point does)."""

import numerics  # noqa: F401
