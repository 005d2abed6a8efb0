"""ilc_topics' own tests (colcon test): the checks every plant, driver and learner relies on."""

import numpy as np
from ilc_topics.validation import feedforward_problem, from_field, to_array, vector_problem


def test_field_round_trip_is_exact():
    u = np.random.default_rng(0).standard_normal(1999)
    assert np.array_equal(from_field(to_array(u)), u)


def test_vectors_of_the_wrong_length_or_with_non_finite_samples_are_named():
    assert vector_problem("input", np.zeros(3), 4) == "input has 3 samples, expected 4"
    assert vector_problem("input", np.array([0.0, np.nan, np.inf]), 3) == \
        "input has 2 non-finite sample(s), first at k=1"
    assert vector_problem("input", np.zeros(4), 4) is None


def test_feedforward_for_another_plant_or_sample_time_is_refused():
    u = np.zeros(10)
    assert "is for plant 'lag'" in feedforward_problem("printhead", 10, "lag", u, 1e-3, 1e-3)
    assert "sample time" in feedforward_problem("lag", 10, "lag", u, 2e-3, 1e-3)
    assert feedforward_problem("lag", 10, "lag", u, 1e-3, 1e-3) is None
