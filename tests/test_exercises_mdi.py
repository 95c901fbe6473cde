import numpy as np
import pytest

from cgm_lite.mdi.cgm import action_loss
from cgm_lite.mdi.convformer import receptive_field
from cgm_lite.mdi.dual_attention import dual_attention_rule
from cgm_lite.exercises.convformer import check_receptive_field, measured_receptive_field
from cgm_lite.exercises.decoder_and_cgm import check_action_loss
from cgm_lite.exercises.dual_attention import check_dual_rule, measured_dual_dependencies


def test_measured_receptive_field_matches_the_formula():
    for window, n in [(2, 1), (6, 1), (3, 2)]:
        assert measured_receptive_field(window, n) == n * (receptive_field(window) - 1) + 1


def test_measured_dual_dependencies_match_the_rule():
    s, a = measured_dual_dependencies(4)
    rs, ra = dual_attention_rule(4)
    assert np.array_equal(s, rs.numpy()) and np.array_equal(a, ra.numpy())


def test_checkers_accept_right_and_reject_wrong_answers(capsys):
    check_receptive_field.strict(lambda L, n: 2 * n * (L - 1) + 1)
    check_dual_rule.strict(lambda n: tuple(t.numpy() for t in dual_attention_rule(n)))
    check_action_loss.strict(action_loss)
    assert capsys.readouterr().out.count("Correct") == 3
    with pytest.raises(AssertionError, match="TWO"):
        check_receptive_field.strict(lambda L, n: n * (L - 1) + 1)
    with pytest.raises(AssertionError, match="see key"):
        check_dual_rule.strict(lambda n: tuple(t.numpy() for t in dual_attention_rule(n))[::-1])
    with pytest.raises(AssertionError, match="leave them out of the mean"):
        check_action_loss.strict(lambda p, t, m: ((p - t) ** 2).mean())
