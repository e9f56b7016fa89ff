"""Path generation and speed profiles.

The stage's entry point is :func:`ccr.optimize.optimize.optimize` (``Timeline -> Motions``).
This package module stays light: importing a submodule such as ``ccr.optimize.control`` must
not pull in CasADi.
"""
