"""What ``python -m arlo_dag run PIPELINE`` calls when a pipeline file defines a tuner.

A pipeline file that tunes defines, at module level, ``tuner`` (a :class:`Tuner`) and the original
inputs ``train_data`` and/or ``env`` (either may be absent).  The CLI runs the file (``runpy``),
then calls::

    tune_from_namespace(namespace, executor=make_executor(workers, scheduler), store=store)

which is ``namespace['tuner'].tune(train_data=namespace.get('train_data'), env=namespace.get('env'),
executor=executor, store=store)``.
"""

from ..errors import PipelineFileError

__all__ = ["find_tuners", "tune_from_namespace"]


def find_tuners(namespace):
    """``{name: Tuner}`` of the module-level tuners of a pipeline file's namespace (``tuner`` first)."""
    from .base import Tuner

    found = {k: v for k, v in namespace.items() if isinstance(v, Tuner) and not k.startswith("_")}
    return dict(sorted(found.items(), key=lambda kv: (kv[0] != "tuner", kv[0])))


def tune_from_namespace(namespace, executor=None, store=None, resume=True):
    """Run the file's ``tuner`` (or its only tuner) on its ``train_data`` / ``env``.

    Returns:
        tuple: ``(best_agent, best_agent_eval)`` as :meth:`Tuner.tune` returns.

    Raises:
        PipelineFileError: the namespace defines no tuner, or several and none named ``tuner``.
    """
    tuners = find_tuners(namespace)
    if not tuners:
        raise PipelineFileError("the pipeline file defines no Tuner ('tuner = TunerOptuna(...)').")
    if "tuner" not in tuners and len(tuners) > 1:
        raise PipelineFileError(f"the pipeline file defines several tuners {sorted(tuners)}: name one 'tuner'.")
    tuner = next(iter(tuners.values()))
    return tuner.tune(train_data=namespace.get("train_data"), env=namespace.get("env"), executor=executor,
                      store=store, resume=resume)
