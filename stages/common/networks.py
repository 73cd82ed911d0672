"""Module-level PyTorch networks for the online blocks, and :class:`TorchPredictor`.

The reference builds its default networks as classes defined inside ``_default_network()``; such a
class exists only in the process that ran the function, so a pickled policy cannot be loaded on a
Dask worker or from the cache (the reference's known issue).  Here every default network is a
module-level class (one hidden layer of ``n_features=16`` ReLU units, as the reference's defaults),
and a learnt policy travels as a :class:`TorchPredictor`: the network's class, its constructor
arguments and torch's own ``state_dict``.

All networks take MushroomRL's constructor convention ``(input_shape, output_shape, n_features=16,
**kwargs)`` and accept a single state (1-d) or a batch (2-d) of states.
"""

import copy

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = ["DQNNetwork", "ActorNetwork", "CriticNetwork", "TorchPredictor", "PREDICTOR_OUTPUTS"]


def _flat_batch(x):
    """``(batch, features)`` float tensor from a 1-d or n-d tensor; also whether it was one sample."""
    x = x.float()
    single = x.dim() == 1
    if single:
        x = x.unsqueeze(0)
    return x.reshape(x.shape[0], -1), single


class _OneHidden(nn.Module):
    """``Linear(n_input, n_features) -> ReLU -> Linear(n_features, n_output)`` (Xavier initialised)."""

    def __init__(self, n_input, n_output, n_features=16):
        super().__init__()
        self.init_kwargs = None  # set by subclasses: what rebuilds the network
        self._h1 = nn.Linear(int(n_input), int(n_features))
        self._h2 = nn.Linear(int(n_features), int(n_output))
        nn.init.xavier_uniform_(self._h1.weight, gain=nn.init.calculate_gain("relu"))
        nn.init.xavier_uniform_(self._h2.weight, gain=nn.init.calculate_gain("linear"))

    def _net(self, x):
        return self._h2(F.relu(self._h1(x)))


class DQNNetwork(_OneHidden):
    """Q-network: a state maps to one Q-value per action.

    Args:
        input_shape (tuple): observation shape; output_shape (tuple): ``(n_actions,)``;
        n_features (int, 16): hidden ReLU units.

    ``forward(state, action=None)`` returns all Q-values, or those of ``action`` (MushroomRL's DQN).
    """

    def __init__(self, input_shape, output_shape, n_features=16, **kwargs):
        super().__init__(int(np.prod(input_shape)), int(np.prod(output_shape)), n_features)
        self.init_kwargs = {"input_shape": tuple(input_shape), "output_shape": tuple(output_shape),
                            "n_features": int(n_features)}

    def forward(self, state, action=None):
        x, single = _flat_batch(state)
        q = self._net(x)
        if action is None:
            return q[0] if single else q
        action = action.long().reshape(q.shape[0], 1)
        return torch.squeeze(q.gather(1, action), 1)


class ActorNetwork(_OneHidden):
    """A state maps to ``output_shape`` outputs (actor mean, log-std, logits, or a state value).

    Args:
        input_shape (tuple), output_shape (tuple), n_features (int, 16).
    """

    def __init__(self, input_shape, output_shape, n_features=16, **kwargs):
        super().__init__(int(np.prod(input_shape)), int(np.prod(output_shape)), n_features)
        self.init_kwargs = {"input_shape": tuple(input_shape), "output_shape": tuple(output_shape),
                            "n_features": int(n_features)}

    def forward(self, state, **kwargs):
        x, single = _flat_batch(state)
        out = self._net(x)
        return out[0] if single else out


class CriticNetwork(_OneHidden):
    """A (state, action) pair maps to its Q-value (SAC's and DDPG's critic).

    Args:
        input_shape (tuple): ``(obs_dim + action_dim,)``; output_shape (tuple): ``(1,)``;
        n_features (int, 16).
    """

    def __init__(self, input_shape, output_shape, n_features=16, **kwargs):
        super().__init__(int(np.prod(input_shape)), int(np.prod(output_shape)), n_features)
        self.init_kwargs = {"input_shape": tuple(input_shape), "output_shape": tuple(output_shape),
                            "n_features": int(n_features)}

    def forward(self, state, action):
        s, _ = _flat_batch(state)
        a, _ = _flat_batch(action)
        q = self._net(torch.cat((s, a), dim=1))
        return torch.squeeze(q, 1)


PREDICTOR_OUTPUTS = ("identity", "tanh", "argmax")


class TorchPredictor:
    """A picklable ``predict()`` front of a learnt torch network (the policy's approximator).

    Args:
        network (torch.nn.Module): the network (copied; the caller's is not kept).
        output (str, 'identity'): 'identity' (the network's output: Q-values or an action),
            'tanh' (``tanh(out) * scale + centre``: SAC's squashed mean, needs ``low``/``high``) or
            'argmax' (the index of the largest output, as ``array([a])``: discrete actor logits).
        low, high (array, None): action bounds for 'tanh'.
        n_actions (int, None): number of discrete actions (MushroomRL's ``EpsGreedy`` reads it).

    ``predict(x)`` takes one state or a batch and returns numpy arrays.  Pickling stores the
    network's class (a module-level class), its ``init_kwargs`` and its ``state_dict``; a network
    without ``init_kwargs`` is pickled whole (its class must still be importable).

    Raises:
        ValueError: on an unknown ``output`` or 'tanh' without bounds.
    """

    def __init__(self, network, output="identity", low=None, high=None, n_actions=None):
        if output not in PREDICTOR_OUTPUTS:
            raise ValueError(f"TorchPredictor: 'output' must be one of {PREDICTOR_OUTPUTS}, got {output!r}.")
        if output == "tanh" and (low is None or high is None):
            raise ValueError("TorchPredictor: output 'tanh' needs 'low' and 'high'.")
        self.network = copy.deepcopy(network).eval()
        self.output = output
        self.low = None if low is None else np.asarray(low, dtype=float)
        self.high = None if high is None else np.asarray(high, dtype=float)
        self.n_actions = n_actions

    def predict(self, x, **kwargs):
        arr = np.asarray(x, dtype=np.float32)
        with torch.no_grad():
            out = self.network(torch.from_numpy(arr)).detach().cpu().numpy().astype(float)
        single = arr.ndim == 1
        if self.output == "tanh":
            out = np.tanh(out) * 0.5 * (self.high - self.low) + 0.5 * (self.high + self.low)
        elif self.output == "argmax":
            out2 = np.atleast_2d(out)
            out = np.argmax(out2, axis=1).reshape(-1, 1)
            out = out[0] if single else out
        return out

    def __call__(self, x):
        return self.predict(x)

    def parameters_are_finite(self):
        """True when every weight of the network is finite."""
        return all(bool(torch.isfinite(p).all()) for p in self.network.parameters())

    def __getstate__(self):
        state = dict(self.__dict__)
        net = state.pop("network")
        init_kwargs = getattr(net, "init_kwargs", None)
        if init_kwargs is not None:
            state["_net"] = ("state_dict", type(net), init_kwargs,
                             {k: v.detach().cpu().clone() for k, v in net.state_dict().items()})
        else:
            state["_net"] = ("module", net)
        return state

    def __setstate__(self, state):
        state = dict(state)
        how = state.pop("_net")
        if how[0] == "state_dict":
            _, cls, init_kwargs, weights = how
            net = cls(**init_kwargs)
            net.load_state_dict(weights)
        else:
            net = how[1]
        self.__dict__.update(state)
        self.network = net.eval()

    def __repr__(self):
        return f"TorchPredictor({type(self.network).__name__}, output={self.output!r})"
