"""The Q-network (torch). Shared by training and export; the robot never imports it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NetworkConfig:
    """MLP shape. Default = the ROBOTIS ROS 1 network: 64-64 ReLU, dropout 0.2, linear out."""

    hidden: tuple[int, ...] = (64, 64)
    dropout: float = 0.2
    activation: str = "relu"  # relu | tanh | elu

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


class QNetwork(nn.Module):
    """state (B, state_dim) float32 -> Q-values (B, num_actions).

    Layers: [Linear -> activation] per hidden size, Dropout after the last hidden layer (as
    ROBOTIS: Dense 64 ReLU, Dense 64 ReLU, Dropout 0.2, Dense 5 linear), then Linear.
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
        width = self.state_dim
        for h in config.hidden:
            layers += [nn.Linear(width, int(h)), _ACTIVATIONS[config.activation]()]
            width = int(h)
        if config.dropout > 0:
            layers.append(nn.Dropout(config.dropout))
        layers.append(nn.Linear(width, self.num_actions))
        self.net = nn.Sequential(*layers)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.net(state)


def lecun_uniform_(module: nn.Module, generator: torch.Generator | None = None) -> nn.Module:
    """Keras ``kernel_initializer='lecun_uniform'`` on every Linear of ``module`` (in place):
    weights U(-sqrt(3 / fan_in), +sqrt(3 / fan_in)), biases 0 (Keras Dense's default)."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear):
                limit = math.sqrt(3.0 / m.in_features)
                m.weight.uniform_(-limit, limit, generator=generator)
                if m.bias is not None:
                    m.bias.zero_()
    return module
