"""Controller synthesis: PI rate loops from the linear model, responses, margins, export.

Uses ``aero`` results; knows nothing of ``app``.
"""
