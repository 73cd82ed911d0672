"""Blocks, their declared capabilities, their outputs and the stage contract.

A block's work is one **pure stage function**::

    @stage(version="1")
    def my_stage(params: dict, data: TabularDataSet | None, env: EnvSpec | None, seed: int) -> BlockOutput

registered on the block class as ``stage_function = staticmethod(my_stage)``.  It reads nothing
global, mutates none of its inputs and is deterministic given ``seed``.  The decorator only records
the version.  The engine hashes the function together with all the code it reaches (helpers,
classes, module-level values; see :mod:`arlo_dag.identity.hashing`) and the versions of the libraries it
uses, so the version is the one knob left for what the hasher cannot see (a data file the stage
reads, an external program it runs): bump it then.
"""

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.spaces import is_discrete
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.units.environment import as_env_spec

if TYPE_CHECKING:
    F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["Capabilities", "BlockOutput", "stage", "PIPELINE_TYPES", "UNHASHED_SETTINGS"]

PIPELINE_TYPES = ("online", "offline")

# Block settings that change only logging: never part of a cache key.
UNHASHED_SETTINGS = ("block_verbosity",)


def stage(version: str = "1") -> "Callable[[F], F]":
    """Record that a function is a stage, and its version.  It does nothing else.

    Args:
        version (str, '1'): bump it when the stage's output changes for a reason the hasher cannot
            see (code and library changes are seen); it is part of the stage's cache key.
    """

    def record(fn: "F") -> "F":
        setattr(fn, "__arlo_stage_version__", str(version))  # noqa: B010 - a mark on a function of any type
        return fn

    return record


@dataclass(frozen=True)
class Capabilities:
    """What kind of problem a block works on, declared once per block class."""

    online: bool = True
    offline: bool = True
    box_actions: bool = True
    discrete_actions: bool = True
    box_observations: bool = True
    discrete_observations: bool = True

    def problems(self, pipeline_type: str, action_space: Any, observation_space: Any) -> list[str]:
        """The reasons this block cannot work on a ``pipeline_type`` run with these spaces (None: unknown):
        empty when it can."""
        out = []
        if pipeline_type == "online" and not self.online:
            out.append("it does not work on online RL")
        if pipeline_type == "offline" and not self.offline:
            out.append("it does not work on offline RL")
        if action_space is not None:
            if is_discrete(action_space) and not self.discrete_actions:
                out.append("it does not work on Discrete action spaces")
            if not is_discrete(action_space) and not self.box_actions:
                out.append("it does not work on Box action spaces")
        if observation_space is not None:
            if is_discrete(observation_space) and not self.discrete_observations:
                out.append("it does not work on Discrete observation spaces")
            if not is_discrete(observation_space) and not self.box_observations:
                out.append("it does not work on Box observation spaces")
        return out


class BlockOutput(AbstractUnit):
    """What a block returns.

    Args:
        obj_name (str): name of the output.
        train_data (TabularDataSet, None), env (EnvSpec, None), policy (BasePolicy, None),
        policy_eval (dict, None): ``{'eval_mean', 'eval_var', 'per_episode'}``.
        extras (dict, None): further named artefacts (learning curve, selected features...).
        seeder (int, 2), log_mode (str, 'console'), checkpoint_log_path (str, None), verbosity (int, 3),
            n_jobs (int, 1), job_type (str, 'process'): the :class:`AbstractUnit` arguments.
    """

    def __init__(self, obj_name: str, seeder: int = 2, log_mode: str = "console", checkpoint_log_path: str | None = None,
                 verbosity: int = 3, n_jobs: int = 1, job_type: str = "process", train_data: Any = None,
                 env: Any = None, policy: Any = None, policy_eval: dict[str, Any] | None = None,
                 extras: dict[str, Any] | None = None) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.train_data = train_data
        self.env = as_env_spec(env, f"{obj_name}.env")
        self.policy = policy
        self.policy_eval = policy_eval
        self.extras = dict(extras or {})

    @property
    def n_outputs(self) -> int:
        """How many of dataset, environment, policy and evaluation the output holds."""
        return sum(x is not None for x in (self.train_data, self.env, self.policy, self.policy_eval))

    def make_policy_deterministic(self) -> "BlockOutput":
        """Turn the policy deterministic, in place (see :meth:`BasePolicy.make_deterministic`).

        Q-regressor policies become the greedy policy of their Q-function (random tie-breaking),
        'generic_regressor' ones output their approximator's prediction.  Afterwards
        :class:`DiscountedReward` can evaluate it in batch.

        Returns:
            BlockOutput: self.

        Raises:
            ArloValueError: when there is no policy or it has no approximator.
        """
        if self.policy is None or getattr(self.policy, "approximator", None) is None:
            raise ArloValueError(f"'{self.obj_name}': the policy has no approximator: it cannot be made deterministic.")
        if hasattr(self.policy, "make_deterministic"):
            self.policy.make_deterministic()
            return self
        from mushroom_rl.policy import DeterministicPolicy

        if not isinstance(self.policy.policy, DeterministicPolicy):
            self.policy.policy = DeterministicPolicy(self.policy.approximator)
        return self

    def replace(self, **changes: Any) -> "BlockOutput":
        """A shallow copy with the members named in ``changes`` replaced (stages use this to pass inputs
        through); an ``env`` is made an EnvSpec."""
        new = copy.copy(self)
        new.extras = dict(self.extras)
        for k, v in changes.items():
            setattr(new, k, as_env_spec(v) if k == "env" else v)
        return new

    def __repr__(self) -> str:
        parts = [f"{k}={type(getattr(self, k)).__name__}" for k in ("train_data", "env", "policy")
                 if getattr(self, k) is not None]
        if self.policy_eval is not None:
            parts.append(f"eval_mean={self.policy_eval.get('eval_mean')!r}")
        return f"BlockOutput({self.obj_name!r}, {', '.join(parts)})"


