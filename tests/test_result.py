"""reconstruction.result: what a reconstruction reports, and whether its model is usable."""

from dataclasses import replace

import numpy as np

import o3d_building as ob


def test_a_result_says_why_it_is_not_usable_and_sums_itself_up():
    result = ob.reconstruct(ob.samples.load("gable"), return_result=True)
    assert result.usable and result.unusable_reason == ""
    summary = result.summary()
    assert f"{len(result.polygons)} faces" in summary and "watertight" in summary and "solver optimal" in summary
    little = replace(result, flags=["explains_little"])
    assert not little.usable and "too few" in little.unusable_reason and "DOUBTFUL: explains_little" in little.summary()
    open_model = replace(result, watertight=False)
    assert not open_model.usable and open_model.unusable_reason == "no closed model" and "NOT watertight" in open_model.summary()


def test_faces_resting_mainly_on_predictions_are_counted():
    result = ob.reconstruct(ob.samples.load("gable"), return_result=True)
    shares = np.zeros(len(result.polygons))
    shares[:2] = [0.6, 0.9]
    assert replace(result, predicted_share=shares).predicted_faces == 2 and result.predicted_faces == 0
