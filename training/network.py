"""The Q-network (torch). Shared by training and export; the robot never imports it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from itertools import islice

import torch
from torch import nn


@dataclass(frozen=True)
class NetworkConfig:
    """MLP shape. Default = the ROBOTIS ROS 1 network: 64-64 ReLU, dropout 0.2, linear out.

    ``pool_groups`` (empty = off): the min-pooled view of a warm start (view input ``j`` = the minimum
    of the state's entries ``pool_groups[j]``; :class:`QNetwork`). ``dueling``: Q = V + A - mean(A).
    ``conv_channels`` (empty = off): a circular 1-D convolution over the beams before the MLP
    (:class:`ScanConv`) on the state's first ``scan_shape = (scans, beams)`` entries (plus range-rate
    channels with ``conv_rates``), kernel ``conv_kernel``; docs/training.md, "Module notes"."""

    hidden: tuple[int, ...] = (64, 64)
    dropout: float = 0.2
    activation: str = "relu"  # relu | tanh | elu
    pool_groups: tuple[tuple[int, ...], ...] = ()
    dueling: bool = False
    conv_channels: tuple[int, ...] = ()
    conv_kernel: int = 5
    conv_rates: bool = False
    scan_shape: tuple[int, ...] = ()  # (scans, beams) of the state's head, with conv_channels

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "pool_groups", tuple(tuple(int(i) for i in g) for g in self.pool_groups))
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        object.__setattr__(self, "scan_shape", tuple(int(c) for c in self.scan_shape))
        if any(not g or min(g) < 0 for g in self.pool_groups):
            raise ValueError("network pool_groups: every group needs >= 1 index >= 0")
        if self.conv_channels:
            if len(self.scan_shape) != 2 or min(self.scan_shape) < 1:
                raise ValueError("network conv_channels: needs scan_shape = (scans, beams), both >= 1")
            if self.conv_kernel < 1 or self.conv_kernel % 2 == 0 or self.conv_kernel > self.scan_shape[1]:
                raise ValueError("network conv_kernel: must be odd, >= 1 and <= the number of beams")
            if min(self.conv_channels) < 1:
                raise ValueError("network conv_channels: every layer needs >= 1 channel")
            if self.pool_groups:
                raise ValueError("network conv_channels: not with pool_groups")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["pool_groups"] = [list(g) for g in self.pool_groups]
        d["conv_channels"] = list(self.conv_channels)
        d["scan_shape"] = list(self.scan_shape)
        return d


_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


class ScanConv(nn.Module):
    """state (B, state_dim) -> (B, C x beams + state_dim - scans x beams): circular 1-D convs over
    the beams of the state's scans (see :class:`NetworkConfig`), then the rest of the state.

    Wrap-around padding is written as slices and a concatenation (ONNX Slice + Concat at
    opset 17; ``Pad`` mode ``wrap`` needs opset 19).
    """

    def __init__(self, config: "NetworkConfig") -> None:
        super().__init__()
        self.scans, self.beams = config.scan_shape
        self.rates = bool(config.conv_rates)
        self.pad = config.conv_kernel // 2
        width = self.scans + (self.scans - 1 if self.rates else 0)
        convs = []
        for c in config.conv_channels:
            convs.append(nn.Conv1d(width, c, config.conv_kernel))
            width = c
        self.convs = nn.ModuleList(convs)
        self.act = _ACTIVATIONS[config.activation]()
        self.out_channels = width

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        n = self.scans * self.beams
        x = state[:, :n].reshape(-1, self.scans, self.beams)  # row i = the scan i periods ago
        if self.rates:
            x = torch.cat([x, x[:, :-1] - x[:, 1:]], dim=1)
        p = self.pad
        for conv in self.convs:
            if p:
                x = torch.cat([x[:, :, -p:], x, x[:, :, :p]], dim=2)
            x = self.act(conv(x))
        return torch.cat([x.flatten(1), state[:, n:]], dim=1)

    def output_dim(self, state_dim: int) -> int:
        return self.out_channels * self.beams + state_dim - self.scans * self.beams


class QNetwork(nn.Module):
    """state (B, state_dim) float32 -> Q-values (B, num_actions).

    [Linear -> activation] per hidden size, Dropout after the last hidden layer (as ROBOTIS), then
    Linear. With ``config.pool_groups``: the narrow network on the min-pooled view plus a
    zero-initialised first layer ``full`` on the whole state (the narrow Q-values bit for bit at
    start). With ``config.dueling``: ``Q = V + A - mean_a A`` on the last hidden layer. The ONNX ops of
    each: docs/training.md, "Module notes"."""

    def __init__(self, state_dim: int, num_actions: int, config: NetworkConfig | None = None) -> None:
        super().__init__()
        config = config or NetworkConfig()
        if config.activation not in _ACTIVATIONS:
            raise ValueError(f"network activation: {config.activation!r} not in {sorted(_ACTIVATIONS)}")
        self.state_dim = int(state_dim)
        self.num_actions = int(num_actions)
        self.config = config
        layers: list[nn.Module] = []
        pool = config.pool_groups
        width = len(pool) if pool else self.state_dim
        self.conv: ScanConv | None = None
        if config.conv_channels:
            if config.scan_shape[0] * config.scan_shape[1] > self.state_dim:
                raise ValueError(f"network scan_shape {config.scan_shape}: more entries than state_dim {state_dim}")
            self.conv = ScanConv(config)
            width = self.conv.output_dim(self.state_dim)
        for h in config.hidden:
            layers += [nn.Linear(width, int(h)), _ACTIVATIONS[config.activation]()]
            width = int(h)
        if config.dropout > 0:
            layers.append(nn.Dropout(config.dropout))
        layers.append(nn.Linear(width, self.num_actions))
        self.net = nn.Sequential(*layers)
        self.full: nn.Linear | None = None
        if pool:
            if max(max(g) for g in pool) >= self.state_dim:
                raise ValueError(f"network pool_groups: an index is >= state_dim {self.state_dim}")
            g = max(len(x) for x in pool)  # ragged groups padded with their first index (min is idempotent)
            idx = torch.tensor([list(x) + [x[0]] * (g - len(x)) for x in pool], dtype=torch.long)
            self.register_buffer("pool_index", idx, persistent=False)  # derived from the config, not saved
            self.full = nn.Linear(self.state_dim, int(config.hidden[0]), bias=False)
            nn.init.zeros_(self.full.weight)
        self.value: nn.Linear | None = nn.Linear(width, 1) if config.dueling else None

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        last = len(self.net) - 1  # the output Linear (the advantage head when dueling)
        if self.full is None:
            h = state if self.conv is None else self.conv(state)
            for layer in islice(self.net, 0, last):
                h = layer(h)
        else:
            view = state.index_select(-1, self.pool_index.flatten()).unflatten(-1, self.pool_index.shape).amin(dim=-1)
            h = self.net[0](view) + self.full(state)
            for layer in islice(self.net, 1, last):
                h = layer(h)
        out = self.net[last](h)
        if self.value is None:
            return out
        # mean over actions as a sum x 1/A: ONNX ReduceSum (ReduceMean does not convert from opset 18 to 17)
        return self.value(h) + out - out.sum(dim=-1, keepdim=True) * (1.0 / self.num_actions)

    def warm_start_from(self, narrow: "QNetwork") -> None:
        """The weights of ``narrow`` (a plain MLP on this network's pooled view: same hidden sizes,
        activation and actions) into ``net``; ``full`` set to zero. Q is then ``narrow``'s on the view."""
        if self.full is None or narrow.full is not None:
            raise ValueError("warm_start_from: needs a pooled network and a plain (unpooled) source")
        with torch.no_grad():
            self.net.load_state_dict(narrow.net.state_dict())
            self.full.weight.zero_()

    def dueling_from(self, plain: "QNetwork") -> None:
        """The Q-function of ``plain`` (the same network without the dueling head) as this dueling
        network's: hidden layers copied, A = plain's output layer, V = the mean of its rows, so
        ``V + A - mean(A)`` is plain's ``W h + b`` (equal up to float rounding)."""
        if self.value is None or plain.value is not None or plain.config != replace(self.config, dueling=False):
            raise ValueError("dueling_from: needs a dueling network and the same network without the head")
        with torch.no_grad():
            self.net.load_state_dict(plain.net.state_dict())
            if self.full is not None:
                self.full.load_state_dict(plain.full.state_dict())
            out = plain.net[-1]
            self.value.weight.copy_(out.weight.mean(dim=0, keepdim=True))
            self.value.bias.copy_(out.bias.mean().reshape(1))


def lecun_uniform_(module: nn.Module, generator: torch.Generator | None = None) -> nn.Module:
    """Keras ``kernel_initializer='lecun_uniform'`` on every Linear of ``module`` (in place):
    weights U(-sqrt(3 / fan_in), +sqrt(3 / fan_in)), biases 0 (Keras Dense's default).
    A pooled QNetwork's ``full`` layer stays zero (it joins through training)."""
    skip = {id(m.full) for m in module.modules() if isinstance(m, QNetwork) and m.full is not None}
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear) and id(m) not in skip:
                limit = math.sqrt(3.0 / m.in_features)
                m.weight.uniform_(-limit, limit, generator=generator)
                if m.bias is not None:
                    m.bias.zero_()
    return module
