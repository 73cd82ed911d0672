"""The MEPOL policy (after Mutti et al.'s code): :func:`GaussianPolicy`, the torch network trained by
:func:`stages.data.mepol_algorithm.run_mepol`, and :class:`MEPOLPolicy`, the learnt policy as an object
with ``draw_action(state)`` that data extraction uses.  Torch is imported on first use only."""

import numpy as np

__all__ = ["GaussianPolicy", "MEPOLPolicy", "torch_module"]


def torch_module():
    """The ``torch`` module, imported on first use (``import stages`` does not import torch)."""
    import torch

    return torch


# -- the policy -------------------------------------------------------------------------------------------
def GaussianPolicy(num_features, action_dim, hidden_sizes=(300, 300), activation=None, log_std_init=-0.5):
    """A Gaussian MLP policy (the authors' ``GaussianPolicy``), as a torch module in float64.

    ``mean = MLP(s)`` (Xavier-uniform weights), state-independent ``log_std`` initialised at
    ``log_std_init``.  Methods: ``forward(x, deterministic=False) -> (mean, sample)``,
    ``get_log_p(states, actions)``.
    """
    torch = torch_module()
    nn = torch.nn
    activation = nn.ReLU if activation is None else activation

    class _GaussianPolicy(nn.Module):
        def __init__(self):
            super().__init__()
            layers, width = [], num_features
            for h in hidden_sizes:
                layers += [nn.Linear(width, int(h)), activation()]
                width = int(h)
            self.net = nn.Sequential(*layers)
            self.mean = nn.Linear(width, action_dim)
            self.log_std = nn.Parameter(log_std_init * torch.ones(action_dim, dtype=torch.float64))
            for layer in list(self.net) + [self.mean]:
                if isinstance(layer, nn.Linear):
                    nn.init.xavier_uniform_(layer.weight)
                    nn.init.zeros_(layer.bias)
            self.double()

        def forward(self, x, deterministic=False, generator=None):
            mean = self.mean(self.net(x))
            if deterministic:
                return mean, mean
            noise = torch.randn(mean.shape, dtype=mean.dtype, generator=generator)
            return mean, mean + noise * torch.exp(self.log_std)

        def get_log_p(self, states, actions):
            mean = self.mean(self.net(states))
            return torch.sum(-0.5 * (np.log(2 * np.pi) + 2 * self.log_std
                                     + (actions - mean) ** 2 / torch.exp(self.log_std) ** 2), dim=1)

    return _GaussianPolicy()


class MEPOLPolicy:
    """The learnt policy as an object with ``draw_action(state)`` (what data extraction needs).

    Holds the network's state dict (numpy arrays) and its architecture; actions are drawn from the
    Gaussian (``deterministic`` False) and clipped to the action space.

    Args:
        state (dict): ``{name: ndarray}`` of the GaussianPolicy.
        num_features, action_dim (int), hidden_sizes (list), activation (class), low, high (ndarray),
        seed (int): seeds the action noise.  deterministic (bool, False): output the mean.
    """

    def __init__(self, state, num_features, action_dim, hidden_sizes, activation, low, high, seed=0,
                 deterministic=False):
        self.state = {k: np.asarray(v) for k, v in state.items()}
        self.num_features, self.action_dim = int(num_features), int(action_dim)
        self.hidden_sizes, self.activation = list(hidden_sizes), activation
        self.low, self.high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self._net = None
        self._rng = np.random.default_rng(self.seed)

    def reseed(self, seed):
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        return self

    def network(self):
        if self._net is None:
            torch = torch_module()
            net = GaussianPolicy(self.num_features, self.action_dim, self.hidden_sizes, self.activation)
            net.load_state_dict({k: torch.as_tensor(v) for k, v in self.state.items()})
            self._net = net.eval()
        return self._net

    def draw_action(self, state):
        torch = torch_module()
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(state, dtype=np.float64).reshape(1, -1))
            mean = self.network()(x, deterministic=True)[0].numpy()[0]
        if not self.deterministic:
            mean = mean + self._rng.standard_normal(self.action_dim) * np.exp(self.state["log_std"])
        return np.clip(mean, self.low, self.high)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_net"}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._net = None
