"""Modular aircraft model: module catalog, assembly files, resolved geometry, strips, meshes, mass.

Knows nothing of ``aero``, ``synth`` or ``app``.  Conventions: :mod:`geometry.conventions`.
"""
