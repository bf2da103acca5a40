"""sb3_hybrid.common.fastpath: its switch, and the public route it falls back to giving the same numbers."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

import pytest
import torch as th

from sb3_hybrid import MPDQN, PDQN, TSMPDQN
from sb3_hybrid.common import fastpath
from sb3_hybrid.common.envs import HybridReachEnv
from sb3_hybrid.common.utils import clip_grad_norm_, soft_update

SMALL: dict[str, Any] = {"learning_starts": 32, "batch_size": 16, "seed": 0, "policy_kwargs": {"net_arch": [16]}}

WEIGHT_DECAY = {"weight_decay": 0.01}
#: the torch internals the fast path calls; the fallback must call none of them
_PRIVATE_KERNELS = ("_fused_adam_", "_fused_adamw_", "_foreach_lerp_", "_foreach_norm", "_foreach_mul_", "_foreach_add_")


@pytest.fixture(autouse=True)
def _restore_switch():
    yield
    fastpath.set_enabled(None)


def _forbid_private_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail if fastpath.py calls any of the private kernels (torch's own optimizers may: fused Adam does)."""
    for name in _PRIVATE_KERNELS:
        kernel = getattr(th, name)

        def guarded(*args: Any, _name: str = name, _kernel: Any = kernel, **kwargs: Any) -> Any:
            if sys._getframe(1).f_code.co_filename == fastpath.__file__:
                pytest.fail(f"the fallback called th.{_name}")
            return _kernel(*args, **kwargs)

        monkeypatch.setattr(th, name, guarded)


def _trained(cls: type[TSMPDQN], steps: int = 96, **kwargs: Any) -> list[th.Tensor]:
    """Weights and Adam moments after a short run with two learn calls."""
    model = cls("MlpPolicy", HybridReachEnv(), **{**SMALL, **kwargs})
    model.learn(steps // 2)
    model.learn(steps // 2, reset_num_timesteps=False)
    optimizers = (model.actor.optimizer, model.critic.optimizer)
    moments = [t for opt in optimizers for s in opt.state.values() for t in s.values()]
    return [p.detach().clone() for p in model.policy.parameters()] + moments


def _subprocess_enabled(value: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != fastpath.ENV_VAR}
    if value is not None:
        env[fastpath.ENV_VAR] = value
    code = "from sb3_hybrid.common import fastpath; print(fastpath.is_enabled())"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.strip()


def test_the_environment_variable_forces_the_fast_path_off_and_on():
    verified = fastpath._torch_release() in fastpath.VERIFIED_TORCH_RELEASES
    assert _subprocess_enabled(None) == str(verified)
    assert _subprocess_enabled("0") == "False"
    assert _subprocess_enabled("1") == "True"


def test_on_only_for_the_verified_torch_releases(monkeypatch):
    monkeypatch.delenv(fastpath.ENV_VAR, raising=False)
    monkeypatch.setattr(th, "__version__", "2.13.1+cpu")
    fastpath.set_enabled(None)
    assert fastpath.is_enabled()
    monkeypatch.setattr(th, "__version__", "2.99.0")
    fastpath.set_enabled(None)
    assert not fastpath.is_enabled()
    monkeypatch.setenv(fastpath.ENV_VAR, "1")
    fastpath.set_enabled(None)
    assert fastpath.is_enabled()


def test_set_enabled_and_disabled():
    fastpath.set_enabled(True)
    with fastpath.disabled():
        assert not fastpath.is_enabled()
    assert fastpath.is_enabled()
    fastpath.set_enabled(False)
    assert not fastpath.is_enabled()


def test_with_the_fast_path_off_every_network_goes_through_autograd():
    model = TSMPDQN("MlpPolicy", HybridReachEnv(), **SMALL)
    assert model.actor.manual_gradients and model.critic.qf.manual_gradients
    with fastpath.disabled():
        assert not model.actor.manual_gradients and not model.critic.qf.manual_gradients


def test_forced_fallback_trains_with_public_torch_only(monkeypatch):
    untrained = TSMPDQN("MlpPolicy", HybridReachEnv(), **SMALL)
    initial = [p.detach().clone() for p in untrained.policy.parameters()]
    fastpath.set_enabled(False)
    _forbid_private_kernels(monkeypatch)
    trained = _trained(TSMPDQN, steps=64)
    assert all(not th.equal(a, b) for a, b in zip(initial, trained, strict=False))


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (TSMPDQN, {}),
        (MPDQN, {}),
        (TSMPDQN, {"parameter_bounding": "inverting_gradients"}),
        (TSMPDQN, {"policy_kwargs": {"net_arch": [16, 8], "activation_fn": th.nn.Tanh}}),
        (TSMPDQN, {"n_critics": 3, "policy_delay": 2, "policy_kwargs": {"net_arch": [16], "optimizer_kwargs": WEIGHT_DECAY}}),
    ],
)
def test_fast_path_and_fallback_train_bit_for_bit_alike(cls, kwargs):
    fast = _trained(cls, **kwargs)
    with fastpath.disabled():
        fallback = _trained(cls, **kwargs)
    assert len(fast) == len(fallback)
    for a, b in zip(fast, fallback, strict=True):
        assert th.equal(a, b)


def test_fast_path_and_fallback_train_p_dqn_alike():
    """P-DQN's single pass with one parameter: autograd takes dQ/dx through the backward of a 2-D @ 3-D matmul,
    another kernel than the hand-written bmm, so the two routes may differ in the last bit."""
    fast = _trained(PDQN)
    with fastpath.disabled():
        fallback = _trained(PDQN)
    for a, b in zip(fast, fallback, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_multi_tensor_helpers_equal_their_public_route():
    th.manual_seed(0)
    tensors = [th.randn(18, 128), th.randn(128), th.randn(9, 128) * 10]
    sources = [th.randn_like(t) for t in tensors]
    results = []
    for enabled in (True, False):
        fastpath.set_enabled(enabled)
        targets, grads = [t.clone() for t in tensors], [t.clone() for t in tensors]
        soft_update(sources, targets, 0.01)
        clip_grad_norm_(grads, 0.5)
        factors = [th.full((), 0.5), th.full((), 2.0), th.full((), 3.0)]
        scaled = [t.clone() for t in tensors]
        fastpath.mul_(scaled, factors)
        results.append([*targets, *grads, *scaled, *fastpath.norms(tensors)])
    for a, b in zip(*results, strict=True):
        assert th.equal(a, b)


def test_only_a_plain_mlp_starting_with_a_layer_runs_the_written_out_passes():
    plain_mlp = fastpath._is_plain_mlp
    assert plain_mlp(th.nn.Sequential(th.nn.Linear(3, 4), th.nn.ReLU(), th.nn.Linear(4, 2), th.nn.Tanh()))
    assert not plain_mlp(th.nn.Sequential(th.nn.ReLU(), th.nn.Linear(3, 2)))  # would activate the input in place
    assert not plain_mlp(th.nn.Sequential(th.nn.Linear(3, 2, bias=False)))
    assert not plain_mlp(th.nn.Sequential(th.nn.Linear(3, 4), th.nn.ELU(), th.nn.Linear(4, 2)))
    assert not plain_mlp(th.nn.Sequential())
    assert not plain_mlp(None)
