"""The Q-network (torch). Shared by training and export; the robot never imports it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from itertools import islice

import torch
from torch import nn


@dataclass(frozen=True)
class NetworkConfig:
    """MLP shape. Default = the ROBOTIS ROS 1 network: 64-64 ReLU, dropout 0.2, linear out.

    ``pool_groups`` (empty = off): the min-pooled view of a warm start
    (:func:`tb3nav.training.pooling.pool_groups`): view input ``j`` = the minimum of the state's
    entries ``pool_groups[j]``; see :class:`QNetwork`.
    """

    hidden: tuple[int, ...] = (64, 64)
    dropout: float = 0.2
    activation: str = "relu"  # relu | tanh | elu
    pool_groups: tuple[tuple[int, ...], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "pool_groups", tuple(tuple(int(i) for i in g) for g in self.pool_groups))
        if any(not g or min(g) < 0 for g in self.pool_groups):
            raise ValueError("network pool_groups: every group needs >= 1 index >= 0")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["pool_groups"] = [list(g) for g in self.pool_groups]
        return d


_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


class QNetwork(nn.Module):
    """state (B, state_dim) float32 -> Q-values (B, num_actions).

    Layers: [Linear -> activation] per hidden size, Dropout after the last hidden layer (as
    ROBOTIS: Dense 64 ReLU, Dense 64 ReLU, Dropout 0.2, Dense 5 linear), then Linear.

    With ``config.pool_groups`` (a warm start from a narrower state): ``net`` is the narrow
    network, fed the parameter-free view ``view[:, j] = min(state[:, pool_groups[j]])``; a
    second first layer ``full`` (Linear on the whole state, no bias, zero-initialised) is added
    before the first activation: ``act(net[0](view) + full(state))``. With ``full`` at zero the
    Q-values are the narrow network's on the view, bit for bit (0 * x sums to an exact 0 for
    finite states). In ONNX: Gather + ReduceMin, two Gemm/MatMul, Add.
    """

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

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        if self.full is None:
            return self.net(state)
        view = state.index_select(-1, self.pool_index.flatten()).unflatten(-1, self.pool_index.shape).amin(dim=-1)
        h = self.net[0](view) + self.full(state)
        for layer in islice(self.net, 1, None):
            h = layer(h)
        return h

    def warm_start_from(self, narrow: "QNetwork") -> None:
        """The weights of ``narrow`` (a plain MLP on this network's pooled view: same hidden sizes,
        activation and actions) into ``net``; ``full`` set to zero. Q is then ``narrow``'s on the view."""
        if self.full is None or narrow.full is not None:
            raise ValueError("warm_start_from: needs a pooled network and a plain (unpooled) source")
        with torch.no_grad():
            self.net.load_state_dict(narrow.net.state_dict())
            self.full.weight.zero_()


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
