"""What the offline and online blocks share: torch networks and predictors (:mod:`.networks`), regressors and
feature approximators (:mod:`.approximators`), and the training state a budget point saves and restores
(:mod:`.budget_state`)."""

from .._submodules import submodule_getattr

__getattr__ = submodule_getattr(__name__)
