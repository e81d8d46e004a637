"""Implementation of :mod:`gpdmp.vision` (import from there)."""
