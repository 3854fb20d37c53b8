"""Strip-theory aerodynamics: airfoil data, strip forces, 3D models, trim, derivatives, modes.

Uses ``geometry``; knows nothing of ``synth`` or ``app``.
"""
