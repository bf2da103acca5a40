import pytest
import torch as th

from sb3_hybrid import TSMPDQN
from sb3_hybrid.common import fastpath
from sb3_hybrid.common.envs import HybridReachEnv
from sb3_hybrid.common.fastpath import optimizer_step as step_optimizer
from sb3_hybrid.common.fastpath import zero_grad


def _network() -> th.nn.Module:
    th.manual_seed(0)
    return th.nn.Sequential(th.nn.Linear(5, 8), th.nn.ReLU(), th.nn.Linear(8, 2))


def _train(optimizer_factory, step, steps: int = 4) -> tuple[list[th.Tensor], list[th.Tensor]]:
    """The weights and optimizer state after ``steps`` steps of a fixed regression, each taken by ``step``."""
    net = _network()
    optimizer = optimizer_factory(net)
    data = th.randn(16, 5, generator=th.Generator().manual_seed(1))
    for _ in range(steps):
        zero_grad(optimizer)
        net(data).square().mean().backward()
        step(optimizer)
    state = [t for p in net.parameters() for t in optimizer.state[p].values()]
    return [p.detach().clone() for p in net.parameters()], state


OPTIMIZERS = {
    "adam": lambda net: th.optim.Adam(net.parameters(), lr=1e-2, fused=True),
    "adam_weight_decay_maximize": lambda net: th.optim.Adam(
        net.parameters(), lr=1e-2, fused=True, weight_decay=0.1, maximize=True, betas=(0.8, 0.9)
    ),
    "adamw": lambda net: th.optim.AdamW(net.parameters(), lr=1e-2, fused=True, weight_decay=0.3),
    "two_groups": lambda net: th.optim.Adam(
        [{"params": net[0].parameters()}, {"params": net[2].parameters(), "lr": 3e-3}], lr=1e-2, fused=True
    ),
}


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_step_optimizer_is_torchs_step_bit_for_bit(name):
    ours = _train(OPTIMIZERS[name], step_optimizer)
    torchs = _train(OPTIMIZERS[name], lambda optimizer: optimizer.step())
    for got, want in zip(ours[0] + ours[1], torchs[0] + torchs[1], strict=True):
        assert th.equal(got, want)
    assert not th.equal(ours[0][0], _network()[0].weight)  # the steps moved the weights


def _count_torch_steps(optimizer: th.optim.Optimizer, monkeypatch) -> list[int]:
    """Count the calls of the optimizer class's own step (patched on the class: the optimizer keeps its type and
    gets no instance attribute, either of which is a reason of its own to fall back)."""
    calls = [0]
    cls = type(optimizer)
    torch_step = cls.step

    def counting(self, *args, **kwargs):
        calls[0] += 1
        return torch_step(self, *args, **kwargs)

    monkeypatch.setattr(cls, "step", counting)
    return calls


def _stepped_optimizer(**kwargs) -> tuple[th.nn.Module, th.optim.Optimizer]:
    """A network and its optimizer after one step (the lazy state exists), gradients filled for the next."""
    net = _network()
    optimizer = th.optim.Adam(net.parameters(), **{"lr": 1e-2, **kwargs})
    net(th.ones(3, 5)).sum().backward()
    optimizer.step()
    return net, optimizer


def test_step_optimizer_takes_one_kernel_call_for_a_fused_adam(monkeypatch):
    net, optimizer = _stepped_optimizer(fused=True)
    calls = []
    kernel = th._fused_adam_
    monkeypatch.setattr(th, "_fused_adam_", lambda *a, **k: (calls.append(len(a[0])), kernel(*a, **k)))
    monkeypatch.setattr(th.optim.Adam, "step", lambda self, *a, **k: pytest.fail("took torch's step"))
    before = net[0].weight.detach().clone()
    step_optimizer(optimizer)
    assert calls == [4]  # the four tensors in one call
    assert not th.equal(net[0].weight, before)


@pytest.mark.parametrize(
    "case", ["not_fused", "amsgrad", "missing_gradient", "first_step", "hook", "scheduler", "sgd", "tensor_lr", "fastpath_off"]
)
def test_step_optimizer_falls_back_to_torchs_step(case, monkeypatch):
    kwargs = {"not_fused": {}, "amsgrad": {"fused": True, "amsgrad": True}}.get(case, {"fused": True})
    if case == "tensor_lr":
        kwargs["lr"] = th.tensor(1e-2)
    if case == "sgd":
        net = _network()
        optimizer: th.optim.Optimizer = th.optim.SGD(net.parameters(), lr=0.1)
        net(th.ones(3, 5)).sum().backward()
    elif case == "first_step":
        net = _network()
        optimizer = th.optim.Adam(net.parameters(), lr=1e-2, fused=True)
        net(th.ones(3, 5)).sum().backward()
    else:
        net, optimizer = _stepped_optimizer(**kwargs)
    if case == "missing_gradient":
        net[2].bias.grad = None
    if case == "hook":
        optimizer.register_step_post_hook(lambda *args: None)
    if case == "scheduler":
        th.optim.lr_scheduler.StepLR(optimizer, step_size=10)
    if case == "fastpath_off":
        monkeypatch.setattr(fastpath, "_enabled", False)
    if case == "scheduler":  # its wrapper of the instance's step records the call
        step_optimizer(optimizer)
        assert optimizer._opt_called  # type: ignore[attr-defined]
        return
    calls = _count_torch_steps(optimizer, monkeypatch)
    step_optimizer(optimizer)
    assert calls[0] == 1


def test_zero_grad_drops_every_gradient():
    net, optimizer = _stepped_optimizer(fused=True)
    assert all(p.grad is not None for p in net.parameters())
    zero_grad(optimizer)
    assert all(p.grad is None for p in net.parameters())
    sgd = th.optim.SGD(net.parameters(), lr=0.1)
    net(th.ones(3, 5)).sum().backward()
    zero_grad(sgd)  # another optimizer: its own zero_grad, which drops them too
    assert all(p.grad is None for p in net.parameters())


def test_tsmpdqn_trains_through_the_kernel_call_as_through_torchs_step(monkeypatch):
    """The same run with torch's step and with step_optimizer: the same weights and Adam moments; after the first
    step (which makes Adam's state) TSMPDQN's own steps never call Adam.step."""

    def trained() -> list[th.Tensor]:
        model = TSMPDQN("MlpPolicy", HybridReachEnv(), learning_starts=32, batch_size=16, seed=0,
                        policy_kwargs={"net_arch": [16]})
        model.learn(40)
        model.learn(56, reset_num_timesteps=False)
        optimizers = (model.actor.optimizer, model.critic.optimizer)
        moments = [t for opt in optimizers for s in opt.state.values() for t in s.values()]
        return [p.detach().clone() for p in model.policy.parameters()] + moments

    with monkeypatch.context() as patch:
        patch.setattr(fastpath, "optimizer_step", lambda optimizer: optimizer.step())
        patch.setattr(fastpath, "zero_grad", lambda optimizer: optimizer.zero_grad())
        torchs = trained()
    torch_step = th.optim.Adam.step
    calls = [0]

    def counting(self, *args, **kwargs):
        calls[0] += 1
        return torch_step(self, *args, **kwargs)

    monkeypatch.setattr(th.optim.Adam, "step", counting)
    ours = trained()
    assert calls[0] == 2  # the actor's and the critic's first step only (9 learn steps each)
    assert len(ours) == len(torchs)
    for a, b in zip(ours, torchs, strict=True):
        assert th.equal(a, b)
