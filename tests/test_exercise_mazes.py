"""The checker of notebook 09's exercise on a hand-made two-episode dataset in the U-maze."""
import numpy as np
import pytest

from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.exercises.mazes import check_rtg_share, rtg_share_reference


class Maze:  # the geometry of gymnasium-robotics' 5 x 5 U-maze (4 m cells, centred)
    maze_size_scaling, x_map_center, y_map_center = 4.0, 10.0, 10.0


def two_episodes():
    # episode 1 (3 steps) in cell (1, 1) = x in [-6, -2], y in [2, 6], rewarded at its last step;
    # episode 2 (3 steps): two steps in cell (1, 1) without reward to come, then one elsewhere with reward
    xy = np.array([[-4, 4], [-4, 4], [-4, 4], [-4, 4], [-4, 4], [0, 4]], np.float32)
    obs = np.concatenate([xy, np.zeros((6, 2), np.float32)], axis=1)
    rewards = np.array([0, 0, 1, 0, 0, 1], np.float32)
    timeouts = np.array([0, 0, 1, 0, 0, 1], bool)
    return OfflineDataset(observations=obs, actions=np.zeros((6, 2), np.float32), rewards=rewards,
                          next_observations=obs.copy(), terminals=np.zeros(6, bool), timeouts=timeouts,
                          name="toy", env_id=None)


def test_reference_by_hand():
    # cell (1, 1): RTG = 1, 1, 1 (episode 1) and 1, 1 (episode 2: its reward at step 6 is still to come)
    assert rtg_share_reference(two_episodes(), Maze, (1, 1)) == 1.0
    ds = two_episodes()
    ds.rewards[5] = 0.0
    assert rtg_share_reference(ds, Maze, (1, 1)) == pytest.approx(3 / 5)
    with pytest.raises(ValueError, match=r"no transition of toy lies in cell \(3, 3\)"):
        rtg_share_reference(ds, Maze, (3, 3))


def test_checker_accepts_the_answer_and_names_the_mistakes(capsys):
    ds = two_episodes()
    ds.rewards[:] = [0, 1, 0, 0, 0, 0]  # episode 1 rewarded at its step 2: in (1, 1) RTG > 0 at steps 1, 2 -> 2/5
    check_rtg_share.strict(lambda d, m, c: 2 / 5, ds, Maze, (1, 1))
    assert "40.0 %" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="counts transitions rewarded now"):
        check_rtg_share.strict(lambda d, m, c: 1 / 5, ds, Maze, (1, 1))
    ds2 = two_episodes()
    ds2.rewards[2] = 0.0  # only episode 2 is rewarded (outside the cell): across episodes every step sees it
    with pytest.raises(AssertionError, match="runs past the end of each episode"):
        check_rtg_share.strict(lambda d, m, c: 1.0, ds2, Maze, (1, 1))
    with pytest.raises(AssertionError, match="rtg_share is not written yet"):
        def rtg_share(d, m, c):
            raise NotImplementedError()
        check_rtg_share.strict(rtg_share, ds, Maze, (1, 1))
