"""``pepperjax calibration``: the scenes of a rig profile are estimated as that profile's
``pepperjax estimate`` would estimate them."""

from __future__ import annotations

from pepperjax.config import compose, pipeline_config, to_plain
from pepperjax_apps import calibration as app


def test_rig_thesis_estimates_with_the_profiles_registration_row():
    ideal = app._pipeline_config(compose("calibration"))
    thesis = app._pipeline_config(compose("calibration", ["calibration.rig=thesis"]))
    assert ideal.vision.centre_row_px is None
    assert thesis.vision.centre_row_px == 360.0
    # nothing else of the estimator differs
    assert ideal.cpd == thesis.cpd and ideal.cloud == thesis.cloud and ideal.model == thesis.model


def test_the_glare_limit_is_the_twins_not_the_thesis_rigs():
    ideal = app._pipeline_config(compose("calibration"))
    thesis = app._pipeline_config(compose("calibration", ["calibration.rig=thesis"]))
    off = app._pipeline_config(compose("calibration", ["vision.hotspot_max_area=inf"]))
    assert ideal.vision.hotspot_max_area == 12000
    assert thesis.vision.hotspot_max_area is None  # every glare region filled, as the thesis
    assert off.vision.at(640, 360).hotspot_max_area is None
    est = pipeline_config(to_plain(compose("estimate", ["rig=thesis"])))
    assert est.vision.hotspot_max_area is None
