"""Data blocks: data generation (:mod:`.generation`: a random uniform policy; :mod:`.mepol`: a maximum
entropy exploration policy, with :mod:`.mepol_policy` and :mod:`.mepol_algorithm`) and data preparation
(:mod:`.preparation`: identity and imputation)."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
