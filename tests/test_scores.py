import numpy as np
import pytest

from cgm_lite.data.scores import env_family, normalized_score


def test_reference_points():
    assert normalized_score("hopper", -20.272305) == pytest.approx(0.0)
    assert normalized_score("hopper", 3234.3) == pytest.approx(100.0)
    assert normalized_score("Walker2d-v5", 1.629008 + (4592.3 - 1.629008) / 2) == pytest.approx(50.0)


def test_array_in_array_out():
    out = normalized_score("halfcheetah-medium", np.array([-280.178953, 12135.0]))
    np.testing.assert_allclose(out, [0.0, 100.0])


@pytest.mark.parametrize("name,family", [("Hopper-v5", "hopper"), ("hopper-medium-replay", "hopper"),
                                          ("HalfCheetah-v5", "halfcheetah"), ("maze2d-umaze-v1", "maze2d-umaze")])
def test_env_family(name, family):
    assert env_family(name) == family


def test_unknown_env_suggests():
    with pytest.raises(ValueError, match="did you mean 'hopper'"):
        normalized_score("hoper", 1.0)
    with pytest.raises(ValueError, match="NaN"):
        normalized_score("hopper", [1.0, np.nan])
