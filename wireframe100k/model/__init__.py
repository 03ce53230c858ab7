"""CGGT-style curve instance model: per-view masks of 3D-consistent curves and their class.

A thin rebuild of the paper's architecture with a pluggable backbone (``encoder.py``): an image
encoder per view, cross-view attention, a multi-scale pixel decoder with depth-aware enhancement
(``pixel_decoder.py``), and a Mask2Former-style query decoder whose queries attend over the tokens
of all views at once (``query_decoder.py``), so one query is one 3D curve in every view. Losses
(``losses.py``): Hungarian matching, class-balanced weighted BCE on curve-biased sampled points,
clDice on soft skeletons, curve-depth consistency. ``train.py`` / ``predict.py`` back the
``wireframe100k train`` / ``predict`` commands.

This package imports torch; ``commands.py`` imports it lazily so the CLI starts without it.
"""
