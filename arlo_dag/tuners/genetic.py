""":class:`TunerGenetic`: a genetic algorithm on DEAP whose generations run on the executor.

An individual is the flat dict of ``block_to_opt``'s hyper-parameters (a DEAP ``creator`` class with
a fitness); mutation calls each ``to_mutate`` hyper-parameter's own ``mutate()`` with probability
``prob_point_mutation``.  The search is a :class:`GeneticStrategy` (see :mod:`arlo_dag.tuners.strategy`):
each ``ask`` hands the driver a whole generation, which it runs longest-first on every worker, an
agent equal to another (same hyper-parameters) evaluated once; the next generation is bred once every
agent of this one is told its result.  Every trial is also recorded in an Optuna study (user
attributes ``generation``, ``agent``, ``arlo_trial``; see :mod:`arlo_dag.tuners.studies`), so
``optuna-dashboard`` shows the genetic tuner too.  A trial that fails or returns NaN gets
the worst fitness (-inf when maximising, +inf when minimising) and its offspring start from a fresh
first mutation of every tunable hyper-parameter.

Resume: the search is deterministic given ``seeder`` (the tuner's generator is reset at each
``tune()``), so a rerun of the same problem replays it: a trial whose row is in the table with the
same generation and hyper-parameters takes its result from there instead of running; the first row
that does not match (the code changed) drops it and every later row, which are run again.  Raising
``n_generations`` therefore goes on from where the last run stopped.

Modes (``mode``):
    'generational' (the default, ARLO's): each generation is bred once every agent of the previous one has
        its result, as above.
    'steady_state': an agent is bred and submitted as soon as a worker frees, from the trials finished so
        far (a tournament of 3 among the latest ``n_agents`` of them), so no worker waits for a generation's
        slowest trial; same seed and worker count, same result (see :mod:`arlo_dag.tuners.steady_state`).

Tuning modes (``tuning_mode``):
    'no_elitism': one reserved slot for the mutated best agent of the previous generation, the other
        slots by tournament of 3, all mutated.
    'best_performant_elitism': as above, plus the best agent so far kept as it is (not re-run).
    'pool_elitism': the ``pool_size`` fittest agents seen so far (previous pool and the last
        generation together) each give ``n_agents / pool_size`` mutated offspring.
"""

import copy
import math
from collections.abc import Iterator
from typing import Any, cast

import numpy as np
from deap import base, creator, tools

from arlo_dag.core.errors import ArloValueError, HyperParameterError
from arlo_dag.engine.metric import Metric
from arlo_dag.tuners.base import Tuner
from arlo_dag.tuners.strategy import Candidate, SearchStrategy
from arlo_dag.tuners.studies import StudyRecord, open_study, optuna_log_level
from arlo_dag.tuners.trials import TrialResult
from arlo_dag.units.hyperparameter import HyperParameter
from arlo_dag.units.input_loaders import InputLoader

__all__ = ["TunerGenetic", "GeneticStrategy", "TUNING_MODES", "MODES"]

TUNING_MODES = ("no_elitism", "best_performant_elitism", "pool_elitism")
MODES = ("generational", "steady_state")

# DEAP's classes are created once, at import (creator.create warns when a name is created twice).
if not hasattr(creator, "ArloFitnessMax"):
    creator.create("ArloFitnessMax", base.Fitness, weights=(1.0,))
if not hasattr(creator, "ArloFitnessMin"):
    creator.create("ArloFitnessMin", base.Fitness, weights=(-1.0,))
if not hasattr(creator, "ArloAgentMax"):
    creator.create("ArloAgentMax", dict, fitness=creator.ArloFitnessMax, trial=None, failed=False)
if not hasattr(creator, "ArloAgentMin"):
    creator.create("ArloAgentMin", dict, fitness=creator.ArloFitnessMin, trial=None, failed=False)


class TunerGenetic(Tuner):
    """A genetic algorithm tuner (DEAP): generations of mutated agents, with elitism (see the module docstring).

    Args:
        block_to_opt (Block): a FeatureEngineering or ModelGeneration block, or an RLPipeline.
        eval_metric (Metric): the fitness (its ``higher_is_better`` says which way).
        input_loader (InputLoader): makes each trial's ``train_data`` / ``env``.
        obj_name (str): the tuner's name (and its run directory's).
        seeder (int, 2): seeds the search (the same seeder replays the same search) and the trials.
        output_save_periodicity (int, 25), n_seeds (int, 1), n_holdout_seeds (int, 3), run_dir (str, None),
            create_heatmap (bool, None: True; alias create_explanatory_heatmap), progress (bool, True): see
            :class:`Tuner`.
        **unit_args: the unit arguments by keyword (``log_mode``, ``checkpoint_log_path``, ``verbosity``,
            ``n_jobs``, ``job_type``): see :class:`Tuner`.
        storage (str, 'journal'): where the Optuna study that records the trials lives (see :class:`Tuner`).
        n_agents (int, 10): agents per generation.
        n_generations (int, 100): generations (the first is made of first mutations).
        prob_point_mutation (float, 0.5): probability of mutating each tunable hyper-parameter.
        tuning_mode (str, 'best_performant_elitism'): see the module docstring.
        pool_size (int, None): for 'pool_elitism'; it must divide ``n_agents``.
        mode (str, 'generational'): 'generational' (ARLO's) or 'steady_state' (a new agent as soon as a
            worker frees; see the module docstring).

    Members:
        trial_number (int): trials run so far; population (list): the last generation;
        hall_of_fame (deap.tools.HallOfFame): the best agent so far; study (optuna.Study): the record.

    Raises:
        ArloTypeError: any of :class:`Tuner`'s.
        ArloValueError: any of :class:`Tuner`'s, counts < 1, a probability outside [0, 1], an unknown mode or
            tuning mode, a missing ``pool_size`` or one that does not divide ``n_agents``,
            'best_performant_elitism' with fewer than 2 agents.
    """

    def __init__(self, block_to_opt: Any, eval_metric: Metric, input_loader: InputLoader, obj_name: str,
                 seeder: int = 2, output_save_periodicity: int = 25, n_agents: int = 10, n_generations: int = 100,
                 prob_point_mutation: float = 0.5, tuning_mode: str = "best_performant_elitism",
                 pool_size: int | None = None, n_seeds: int = 1, n_holdout_seeds: int = 3, run_dir: str | None = None,
                 create_heatmap: bool | None = None, progress: bool = True,
                 create_explanatory_heatmap: bool | None = None, storage: Any = "journal", mode: str = "generational",
                 **unit_args: Any) -> None:
        super().__init__(block_to_opt=block_to_opt, eval_metric=eval_metric, input_loader=input_loader,
                         obj_name=obj_name, seeder=seeder, output_save_periodicity=output_save_periodicity,
                         n_seeds=n_seeds, n_holdout_seeds=n_holdout_seeds, run_dir=run_dir,
                         create_heatmap=create_heatmap, progress=progress,
                         create_explanatory_heatmap=create_explanatory_heatmap, storage=storage, **unit_args)
        for name, value in (("n_agents", n_agents), ("n_generations", n_generations)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ArloValueError(f"TunerGenetic '{obj_name}': '{name}' must be an int >= 1, got {value!r}.")
        if not isinstance(prob_point_mutation, (int, float)) or not 0.0 <= prob_point_mutation <= 1.0:
            raise ArloValueError(f"TunerGenetic '{obj_name}': 'prob_point_mutation' must be in [0, 1], got "
                                 f"{prob_point_mutation!r}.")
        if tuning_mode not in TUNING_MODES:
            raise ArloValueError(f"TunerGenetic '{obj_name}': 'tuning_mode' must be one of {TUNING_MODES}, got "
                                 f"{tuning_mode!r}.")
        if mode not in MODES:
            raise ArloValueError(f"TunerGenetic '{obj_name}': 'mode' must be one of {MODES}, got {mode!r}.")
        if tuning_mode == "pool_elitism":
            if isinstance(pool_size, bool) or not isinstance(pool_size, (int, np.integer)) or pool_size < 1:
                raise ArloValueError(f"TunerGenetic '{obj_name}': 'pool_elitism' needs 'pool_size', an int >= 1, got "
                                     f"{pool_size!r}.")
            if n_agents % pool_size:
                raise ArloValueError(f"TunerGenetic '{obj_name}': 'pool_size' ({pool_size}) must divide 'n_agents' "
                                     f"({n_agents}).")
        if tuning_mode == "best_performant_elitism" and n_agents < 2:
            raise ArloValueError(f"TunerGenetic '{obj_name}': 'best_performant_elitism' needs 'n_agents' >= 2.")
        self.n_agents = int(n_agents)
        self.n_generations = int(n_generations)
        self.prob_point_mutation = float(prob_point_mutation)
        self.tuning_mode = tuning_mode
        self.mode = mode
        self.pool_size = None if pool_size is None else int(pool_size)
        self.trial_number = 0
        self.population: list[Any] | None = None
        self.hall_of_fame: Any = None  # a deap.tools.HallOfFame once the search starts
        self.pool: list[Any] = []
        self._individual = creator.ArloAgentMax if eval_metric.higher_is_better else creator.ArloAgentMin
        self.toolbox = base.Toolbox()
        self.study: Any = None  # the optuna.Study once tune() opened it
        self._study_record: Any = None  # a StudyRecord once tune() opened the study
        self._replay: dict[int, dict[str, Any]] = {}
        self.toolbox.register("mutate", self._mutate)

    def _sampler_settings(self) -> dict[str, Any]:
        settings: dict[str, Any] = {"tuner": type(self).__name__, "n_agents": self.n_agents,
                    "prob_point_mutation": self.prob_point_mutation, "tuning_mode": self.tuning_mode,
                    "pool_size": self.pool_size}
        if self.mode != "generational":  # a generational run's problem stays the one it was before modes
            settings["mode"] = self.mode
        return settings

    def _expected_trials(self) -> int:
        per_gen = self.n_agents - (1 if self.tuning_mode == "best_performant_elitism" else 0)
        return self.n_agents + (self.n_generations - 1) * per_gen

    # -- genomes ---------------------------------------------------------------------------------------------
    def _genome(self) -> Any:
        return self._individual(self.block_to_opt.get_params())

    def _clone(self, ind: Any) -> Any:
        new = self._individual({k: copy.deepcopy(hp) for k, hp in ind.items()})
        new.failed = ind.failed
        return new

    def _mutate(self, ind: Any, first_mutation: bool = False) -> Any:
        """Mutate ``ind`` in place (each tunable hp with probability ``prob_point_mutation``).

        A failed parent instead gets a fresh first mutation of every tunable hyper-parameter.
        """
        fresh = ind.failed
        for hp in ind.values():
            if hp.to_mutate and (fresh or self.local_prng.random() < self.prob_point_mutation):
                hp.mutate(first_mutation=first_mutation or fresh, rng=self.local_prng)
        ind.failed = False
        del ind.fitness.values
        ind.trial = None
        return ind

    def _worst(self) -> float:
        return -math.inf if self.eval_metric.higher_is_better else math.inf

    # -- the generations, as a generator of batches -------------------------------------------------------
    def _evaluate(self, generation: int, individuals: list[Any], offset: int = 0) -> Iterator[list[Candidate]]:
        """Yield the candidates of ``individuals`` without a fitness (at most once); an agent whose row the
        table already holds for this generation and configuration takes its result from there.

        The ``agent`` column of a trial is its index in the generation's population (``offset`` + its
        position among the individuals to evaluate); it names the saved agent
        (``agents/gen_<generation>_agent_<agent>_trial_<trial>.pkl``)."""
        todo = [ind for ind in individuals if not ind.fitness.valid]
        batch: list[Candidate] = []
        for position, ind in enumerate(todo):
            number = self.trial_number
            self.trial_number += 1
            ind.trial = number
            hps = {k: hp for k, hp in ind.items() if hp.to_mutate}
            row = self._replayable_row(number, generation, hps)
            if row is not None:
                self._set_fitness(ind, row["status"] == "complete", row["eval_mean"])
            else:
                batch.append(Candidate(number=number, hps=hps, handle=ind,
                                       extra={"generation": generation, "agent": offset + position}))
        if batch:
            yield batch
        self.hall_of_fame.update(individuals)

    def _set_fitness(self, ind: Any, complete: bool, value: float) -> None:
        ind.failed = not complete
        ind.fitness.values = (value if complete else self._worst(),)

    # -- resume: replaying the table ------------------------------------------------------------------------
    def _replayable_row(self, number: int, generation: int,
                        hps: dict[str, HyperParameter]) -> dict[str, Any] | None:
        """The table row of trial ``number`` when it holds this generation and configuration, else None
        (a row that does not match drops itself and every later row: the search went another way)."""
        row = self._replay.get(number)
        if row is None:
            return None
        if row.get("generation") == generation and self.ledger.row_identity(row) == \
                self.ledger.identity(hps, row.get("seeds") or []):
            return row
        self.logger.warning(f"TunerGenetic '{self.obj_name}': trial {number} in the table does not match the "
                            "replayed search (the code changed?): it and the trials after it are run again.")
        self._replay = {}
        self.ledger.drop_from(number)
        self._study_record.restart(self.storage, self.run_dir, self.eval_metric.direction, self.eval_metric.obj_name)
        self.study = self._study_record.study
        self._sync_study()
        return None

    def _select(self, population: list[Any]) -> Any:
        """Tournament of 3 (fewer when the population is smaller)."""
        k = min(3, len(population))
        idx = self.local_prng.choice(len(population), size=k, replace=False)
        return max((population[i] for i in idx), key=lambda ind: ind.fitness)

    # -- the search ------------------------------------------------------------------------------------------
    def _make_strategy(self) -> SearchStrategy:
        import optuna

        optuna.logging.set_verbosity(optuna_log_level(self.verbosity))
        self.study = open_study(self.study_name, self.storage, self.run_dir, self.eval_metric.direction,
                                self.eval_metric.obj_name)
        self._study_record = StudyRecord(self.study, self.flat_names())
        self._sync_study()
        if self.mode == "steady_state":
            from arlo_dag.tuners.steady_state import SteadyStateStrategy

            return SteadyStateStrategy(self, 1 if self.trial_pool is None else self.trial_pool.n_slots)
        return GeneticStrategy(self)

    def _sync_study(self) -> None:
        """Record in the study the rows of the table it does not hold yet (a resumed or cut table)."""
        for row in self.ledger.rows:
            try:
                hps = self.ledger.hps_of_row(row)
            except (ArloValueError, HyperParameterError):  # a row the replay will drop (edited, older code)
                continue
            self._study_record.record(row, hps)

    def _on_row(self, row: dict[str, Any], candidate: Candidate) -> None:
        self._study_record.record(row, candidate.hps)

    def _generations(self) -> Iterator[list[Candidate]]:
        """The genetic algorithm, yielding each generation's candidates (see :class:`GeneticStrategy`)."""
        # the same problem gives the same search: replay what the table already holds
        self.local_prng = np.random.default_rng(self.seeder)
        self.trial_number = 0
        self._replay = {row["trial"]: row for row in self.ledger.rows}
        self.hall_of_fame = tools.HallOfFame(1, similar=lambda a, b: a is b)
        base_genome = self._genome()
        population = [self._mutate(self._clone(base_genome), first_mutation=True) for _ in range(self.n_agents)]
        yield from self._evaluate(0, population)
        pool: list[Any] = []
        for gen in range(1, self.n_generations):
            if self.tuning_mode == "pool_elitism":
                pool = tools.selBest(pool + population, self.pool_size)
                per_parent = self.n_agents // cast(int, self.pool_size)  # pool_size is set for 'pool_elitism'
                offspring = [self._mutate(self._clone(p)) for p in pool for _ in range(per_parent)]
                yield from self._evaluate(gen, offspring)
                population = offspring
                continue
            best_prev = tools.selBest(population, 1)[0]
            offspring = [self._mutate(self._clone(best_prev))]
            keep = []
            if self.tuning_mode == "best_performant_elitism":
                elite = self._clone(self.hall_of_fame[0])
                elite.fitness.values = self.hall_of_fame[0].fitness.values
                elite.trial = self.hall_of_fame[0].trial
                keep = [elite]
            while len(offspring) + len(keep) < self.n_agents:
                offspring.append(self._mutate(self._clone(self._select(population))))
            yield from self._evaluate(gen, offspring, offset=len(keep))
            population = keep + offspring
        if self.tuning_mode == "pool_elitism":
            pool = tools.selBest(pool + population, self.pool_size)
        self.population = population
        self.pool = pool


class GeneticStrategy(SearchStrategy):
    """The genetic search as ask/tell (see :mod:`arlo_dag.tuners.strategy`): ``ask`` returns the next
    generation's agents to evaluate (all at once), or nothing while some of them wait for their result.

    Args:
        tuner (TunerGenetic): its ``_generations()`` breeds the generations.
    """

    def __init__(self, tuner: TunerGenetic) -> None:
        self.tuner = tuner
        self.expected_trials = tuner._expected_trials()
        self._generations = tuner._generations()
        self._outstanding = 0
        self._done = False

    def is_done(self) -> bool:
        """True once the last generation was asked."""
        return self._done

    def ask(self, n_free: int) -> list[Candidate]:
        """The next generation's candidates (all at once, whatever ``n_free``); [] while some are out."""
        if self._done or self._outstanding:
            return []
        try:
            batch = next(self._generations)
        except StopIteration:
            self._done = True
            return []
        self._outstanding = len(batch)
        return batch

    def tell(self, candidate: Candidate, result: TrialResult) -> None:
        """Set the candidate's fitness (the worst for a failed trial)."""
        self.tuner._set_fitness(candidate.handle, result.status == "complete", result.eval_mean)
        self._outstanding -= 1
