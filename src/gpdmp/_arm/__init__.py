"""Private implementation of :mod:`gpdmp.arm` (arm descriptions compiled with MuJoCo).

The public names are re-exported by :mod:`gpdmp.arm`; everything here may move.
"""
