"""``pepperjax calibration``: the scenes of a rig profile are estimated as that profile's
``pepperjax estimate`` would estimate them."""

from __future__ import annotations

from pepperjax.config import compose
from pepperjax_apps import calibration as app


def test_rig_thesis_estimates_with_the_profiles_registration_row():
    ideal = app._pipeline_config(compose("calibration"))
    thesis = app._pipeline_config(compose("calibration", ["calibration.rig=thesis"]))
    assert ideal.vision.centre_row_px is None
    assert thesis.vision.centre_row_px == 360.0
    # nothing else of the estimator differs
    assert ideal.cpd == thesis.cpd and ideal.cloud == thesis.cloud and ideal.model == thesis.model
