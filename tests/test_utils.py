import pytest
import torch as th
from stable_baselines3.common.utils import polyak_update

from sb3_hybrid.common.utils import clip_grad_norm_, soft_update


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


@pytest.mark.parametrize("max_norm", [0.5, 1e3])
def test_clip_grad_norm_matches_torch(max_norm):
    th.manual_seed(1)
    grads = [th.randn(18, 128), th.randn(128), th.randn(9, 128) * 10]
    params = [th.nn.Parameter(th.zeros_like(g)) for g in grads]
    for p, g in zip(params, grads, strict=True):
        p.grad = g.clone()
    th.nn.utils.clip_grad_norm_(params, max_norm)
    ours = [g.clone() for g in grads]
    clip_grad_norm_(ours, max_norm)
    for p, g in zip(params, ours, strict=True):
        assert th.equal(p.grad, g)
    unclipped = th.linalg.vector_norm(th.cat([g.flatten() for g in grads])).item()
    assert unclipped > 0.5  # so that max_norm=0.5 clips and 1e3 leaves the gradients as they were
    norm = th.linalg.vector_norm(th.cat([g.flatten() for g in ours])).item()
    assert norm == pytest.approx(min(max_norm, unclipped), rel=1e-5)
