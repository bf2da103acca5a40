import torch as th
from stable_baselines3.common.utils import polyak_update

from sb3_hybrid.common.utils import soft_update


def test_soft_update_matches_sb3_polyak_update():
    th.manual_seed(0)
    sources = [th.randn(4, 3), th.randn(3)]
    targets = [th.randn(4, 3), th.randn(3)]
    expected = [t.clone() for t in targets]
    polyak_update(sources, expected, 0.1)
    soft_update(sources, targets, 0.1)
    for got, want in zip(targets, expected, strict=True):
        th.testing.assert_close(got, want)
    assert not th.equal(targets[0], sources[0])  # a partial step, not a copy
