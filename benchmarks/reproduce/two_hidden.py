"""Networks with two hidden ReLU layers, the shape mushroom-rl-benchmark uses on MuJoCo (reproduction (d),
PPO / SAC on Hopper).

``stages.common.networks`` has one hidden layer (ARLO's default); mushroom-rl-benchmark's PPO
networks (``TRPONetwork``) and SAC actor/critic networks have two hidden layers of ``n_features``
units.  Same constructor convention as ``stages.common.networks`` (``input_shape, output_shape,
n_features, **kwargs``; ``init_kwargs`` so that ``TorchPredictor`` pickles them by class).
"""

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = ["TwoHiddenActor", "TwoHiddenCritic"]


class _TwoHidden(nn.Module):
    def __init__(self, input_shape, output_shape, n_features=64):
        super().__init__()
        n_in, n_out, n = int(np.prod(input_shape)), int(np.prod(output_shape)), int(n_features)
        self.init_kwargs = {"input_shape": tuple(input_shape), "output_shape": tuple(output_shape), "n_features": n}
        self._h1, self._h2, self._h3 = nn.Linear(n_in, n), nn.Linear(n, n), nn.Linear(n, n_out)
        for layer, gain in ((self._h1, "relu"), (self._h2, "relu"), (self._h3, "linear")):
            nn.init.xavier_uniform_(layer.weight, gain=nn.init.calculate_gain(gain))

    def _net(self, x):
        return self._h3(F.relu(self._h2(F.relu(self._h1(x)))))


def _batch(x):
    x = x.float()
    single = x.dim() == 1
    x = x.unsqueeze(0) if single else x
    return x.reshape(x.shape[0], -1), single


class TwoHiddenActor(_TwoHidden):
    """A state maps to ``output_shape`` outputs (PPO's mean and value, SAC's mean and log-std)."""

    def __init__(self, input_shape, output_shape, n_features=64, **kwargs):
        super().__init__(input_shape, output_shape, n_features)

    def forward(self, state, **kwargs):
        x, single = _batch(state)
        out = self._net(x)
        return out[0] if single else out


class TwoHiddenCritic(_TwoHidden):
    """A (state, action) pair maps to its Q-value (SAC's critic)."""

    def __init__(self, input_shape, output_shape, n_features=64, **kwargs):
        super().__init__(input_shape, output_shape, n_features)

    def forward(self, state, action):
        s, _ = _batch(state)
        a, _ = _batch(action)
        return torch.squeeze(self._net(torch.cat((s, a), dim=1)), 1)
