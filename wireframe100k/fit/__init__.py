"""Curve fitting from multi-view instance masks: lifting, RANSAC/BIC initialisation, Adam refinement.

- ``fit_model(model_data, masks="gt", settings) -> CurvesDocument`` (module ``fit``): the one call;
- ``FitSettings`` (module ``settings``): every threshold and weight;
- stages: ``lift.lift_views``, ``init.candidates``, ``refine.refine`` (torch, imported on use),
  ``snap.snap_endpoints``; ``synthetic`` builds test parts with exact curves.

The command is ``wireframe100k fit``. The method and its choices: docs/fit_eval.md.
"""

from .fit import FitResult, Predictions, fit, fit_model, load_predictions
from .settings import FitSettings

__all__ = ["FitResult", "Predictions", "fit", "fit_model", "load_predictions", "FitSettings"]
