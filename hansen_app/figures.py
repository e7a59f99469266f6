"""The dashboard's figures: those of :mod:`hansen_core.figures`, the one figure source that the
HTML report (:mod:`hansen_core.report`) draws from too, so a page and the report of a run show
the same figures. Pure functions of core results, no streamlit; the pages import them from here."""

from hansen_core.figures import (PARAM_STYLE, PROJECTOR_SCALE, alpha_beta, convergence, nonlinearity_plot,
                                 pole_map, prediction, projector, shared_ranges, signals, study_boxes, time_note)

__all__ = ["signals", "alpha_beta", "nonlinearity_plot", "study_boxes", "convergence", "prediction", "pole_map",
           "projector", "shared_ranges", "time_note", "PARAM_STYLE", "PROJECTOR_SCALE"]
