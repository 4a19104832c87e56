"""`PecanConfig.paper`: the reference code's networks and loop (SPEC §2, VT-Collab/PECAN
`carlo_study/models.py` and `train_model.py`).

The reference computation below is our own transcription of the facts SPEC §2 states, written
with the torch modules the reference uses (nn.Linear layers built after `torch.manual_seed`,
Xavier redraw, a shuffling DataLoader, F.gumbel_softmax, nn.MSELoss, nn.CrossEntropyLoss,
torch.optim.Adam). Both run in this process on this CPU; nothing recorded elsewhere is compared.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional as F
from torch.utils.data import DataLoader, Dataset

from pecan import PecanConfig
from pecan.codec import ActionCodec
from pecan.training import train_pecan


class _Reference(nn.Module):
    """The reference network, built in the reference's order (SPEC §2)."""

    def __init__(self, n_in: int, n_tasks: int, dim: int, n_classes: int) -> None:
        super().__init__()
        self.t1, self.t2, self.t3 = nn.Linear(n_in, 64), nn.Linear(64, 16), nn.Linear(16, n_tasks)
        self.s1, self.s2, self.s3 = nn.Linear(n_in, 64), nn.Linear(64, 16), nn.Linear(16, dim)
        self.d1, self.d2, self.d3 = nn.Linear(n_tasks + dim, 16), nn.Linear(16, 64), nn.Linear(64, n_in)
        self.c = nn.Linear(dim, n_classes)
        for layer in self.modules():
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight, gain=1)
                nn.init.constant_(layer.bias, 0)

    def task(self, x: torch.Tensor) -> torch.Tensor:
        return F.gumbel_softmax(self.t3(torch.tanh(self.t2(torch.relu(self.t1(x))))), tau=1.0, hard=True)

    def style(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.s3(torch.tanh(self.s2(torch.tanh(self.s1(x))))))

    def decode(self, zt: torch.Tensor, zs: torch.Tensor) -> torch.Tensor:
        return self.d3(torch.tanh(self.d2(torch.tanh(self.d1(torch.cat((zt, zs), 1))))))

    def flat(self) -> list[torch.Tensor]:
        """Parameters in PecanNet's order."""
        return [p.detach() for layer in (self.t1, self.t2, self.t3, self.s1, self.s2, self.s3,
                                         self.d1, self.d2, self.d3, self.c) for p in (layer.weight, layer.bias)]


class _Rows(Dataset):
    def __init__(self, data: torch.Tensor) -> None:
        self.data = data

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, i: int) -> torch.Tensor:
        return self.data[i]


def _reference_inputs(trajs: np.ndarray) -> torch.Tensor:
    """31 states picked at truncated linspace indices, per-step deltas flattened, unscaled."""
    idx = np.linspace(0, trajs.shape[1] - 1, num=31, dtype=int)
    picked = trajs[:, idx].reshape(len(trajs), -1)
    d = trajs.shape[2]
    return torch.FloatTensor(picked[:, d:] - picked[:, :-d])


def _reference_train(trajs: np.ndarray, labels: np.ndarray, seed: int, epochs: int) -> _Reference:
    x = _reference_inputs(trajs)
    lab = labels >= 0
    x_lab, y_lab = x[torch.from_numpy(lab)], torch.as_tensor(labels[lab]).long()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = _Reference(x.shape[1], 2, 2, 4)
        loader = DataLoader(_Rows(x), batch_size=8, shuffle=True)
        opt = torch.optim.Adam(model.parameters(), lr=8e-4)
        mse, ce = nn.MSELoss(), nn.CrossEntropyLoss()
        for _ in range(epochs):
            for batch in loader:
                loss = mse(batch, model.decode(model.task(batch), model.style(batch)))
                loss = loss + ce(model.c(model.style(x_lab)), y_lab)
                opt.zero_grad()
                loss.backward()
                opt.step()
    return model


def _toy(n_per_task: int = 6, steps: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Two tasks of (steps, 4) states, 2-D style; the 4 corners labelled in each task."""
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, steps)[:, None]
    trajs, labels = [], []
    for task in range(2):
        for i in range(n_per_task):
            a, b = rng.uniform(-1, 1, 2) if i >= 4 else (2 * (i // 2) - 1, 2 * (i % 2) - 1)
            base = np.hstack([t * (1 + 0.3 * a), t ** 2 * (0.5 + 0.2 * b), np.sin(3 * t + task), t * task])
            trajs.append(base * 10 + rng.normal(0, 0.01, (steps, 4)))
            labels.append(i if i < 4 else -1)
    return np.asarray(trajs), np.asarray(labels)


def _ours_params(model) -> list[torch.Tensor]:
    return [p.detach() for p in model.net.parameters()]


def test_paper_preset_builds_the_reference_layers_activations_and_init() -> None:
    trajs, labels = _toy()
    model = train_pecan(trajs, labels, PecanConfig.paper(2, 2, max_steps=1), seed=7)
    net = model.net
    shapes = [(m.in_features, m.out_features) for m in net.modules() if isinstance(m, nn.Linear)]
    assert shapes == [(120, 64), (64, 16), (16, 2), (120, 64), (64, 16), (16, 2), (4, 16), (16, 64), (64, 120), (2, 4)]
    acts = lambda seq: [type(m).__name__ for m in seq if not isinstance(m, nn.Linear)]  # noqa: E731
    assert acts(net.task_encoder) == ["ReLU", "Tanh"]
    assert acts(net.style_encoder) == ["Tanh", "Tanh"]  # and a tanh on the output (PecanNet.style)
    assert acts(net.decoder) == ["Tanh", "Tanh"]  # linear output
    z = model.encode_styles(trajs)
    assert np.all(np.abs(z) <= 1)
    # the initial weights are those torch.manual_seed(7) + the reference constructor give
    from pecan.checkpoint import build_net
    from pecan.reference import reference_init

    cfg = PecanConfig.paper(2, 2)
    ours = reference_init(build_net(cfg, 120, 4), torch.Generator().manual_seed(7))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(7)
        ref = _Reference(120, 2, 2, 4)
    for a, b in zip([p.detach() for p in ours.parameters()], ref.flat()):
        assert torch.equal(a, b)
    biases = [m.bias for m in ours.modules() if isinstance(m, nn.Linear)]
    assert all(torch.count_nonzero(b) == 0 for b in biases)
    # Xavier-uniform bound sqrt(6 / (fan_in + fan_out)), not torch's default 1/sqrt(fan_in)
    first = ours.task_encoder[0].weight.detach()
    assert float(first.abs().max()) <= np.sqrt(6 / 184) and float(first.abs().max()) > 1 / np.sqrt(120)


def test_two_epochs_of_the_paper_preset_match_the_reference_loop() -> None:
    trajs, labels = _toy()  # 12 demos: batches of 8 and 4 in each epoch
    ours = train_pecan(trajs, labels, PecanConfig.paper(2, 2, max_steps=2), seed=3)
    ref = _reference_train(trajs, labels, seed=3, epochs=2)
    worst = max(float((a - b).abs().max()) for a, b in zip(_ours_params(ours), ref.flat()))
    assert worst < 1e-6, worst
    other = _reference_train(trajs, labels, seed=4, epochs=2)  # the comparison can fail
    assert max(float((a - b).abs().max()) for a, b in zip(_ours_params(ours), other.flat())) > 1e-3


def test_action_codec_picks_states_and_rebuilds_them_from_the_start() -> None:
    trajs, _ = _toy(steps=50)
    codec = ActionCodec.fit(trajs, 31)
    feats = codec.features(trajs)
    assert feats.shape == (12, 120)
    assert np.allclose(feats, _reference_inputs(trajs).numpy())
    back = codec.states(feats, starts=trajs[:, 0])
    picked = np.linspace(0, 49, 31, dtype=int)
    assert back.shape == trajs.shape and np.allclose(back[:, picked], trajs[:, picked], atol=1e-4)
    assert ActionCodec.from_dict(codec.to_dict()).to_dict() == codec.to_dict()


def test_paper_preset_model_round_trips_a_checkpoint(tmp_path) -> None:
    from pecan.methods import load_model

    trajs, labels = _toy()
    model = train_pecan(trajs, labels, PecanConfig.paper(2, 2, max_steps=3), seed=0)
    model.save(tmp_path / "m.pt")
    again = load_model(tmp_path / "m.pt")
    assert np.array_equal(again.decode(np.zeros(2)), model.decode(np.zeros(2)))
    assert np.array_equal(again.reconstruct(trajs), model.reconstruct(trajs))
    assert again.config == model.config


def test_reference_loop_refuses_what_only_our_loop_has() -> None:
    with pytest.raises(ValueError, match="n_restarts=2"):
        PecanConfig.paper(2, 2, n_restarts=2)
    with pytest.raises(ValueError, match="batch_size=None"):
        PecanConfig.paper(2, 2, batch_size=None)
    with pytest.raises(ValueError, match='needs loop="reference"'):
        PecanConfig(2, 2, representation="actions")
    trajs, labels = _toy()
    with pytest.raises(ValueError, match="neither a style measure nor task groups"):
        train_pecan(trajs, labels, PecanConfig.paper(2, 2, max_steps=1), task_groups=np.repeat([0, 1], 6))
