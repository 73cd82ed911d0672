"""Logger, AbstractUnit and load() — the reference's examples, imports changed."""

import glob
import os

import numpy as np
import pytest

from arlo_dag import AbstractUnit, ArloError, Logger, load


def test_logger_initialiser_and_message_format(capsys, tmp_path):
    # __init__(name_obj_logging, verbosity=3, mode='console', log_path=None)
    logger = Logger(name_obj_logging='OnlinePipeline', verbosity=3, mode='console', log_path=None)
    logger.info(msg='Learning the online RL pipeline...')
    logger.debug(msg='not shown at verbosity 3')
    out = capsys.readouterr().out
    assert '[INFO, OnlinePipeline]: Learning the online RL pipeline...' in out
    assert 'not shown' not in out
    both = Logger(name_obj_logging='x', verbosity=4, mode='both', log_path=str(tmp_path))
    both.warning(msg='w')
    both.error(msg='e')
    both.exception(msg='boom')
    files = glob.glob(str(tmp_path / 'ARLO_*.log'))
    assert len(files) == 1
    text = open(files[0]).read()
    assert '[WARNING, x]: w' in text and '[ERROR, x]: e' in text and '[EXCEPTION, x]: boom' in text


def test_abstract_unit_initialiser_and_members():
    unit = AbstractUnit(obj_name='unit', seeder=2, log_mode='console', checkpoint_log_path=None, verbosity=3,
                        n_jobs=1, job_type='process')
    assert isinstance(unit.local_prng, np.random.Generator)
    assert isinstance(unit.logger, Logger)
    assert (unit.backend, unit.prefer) == ('loky', 'processes')
    threads = AbstractUnit(obj_name='t', job_type='thread')
    assert (threads.backend, threads.prefer) == ('threading', 'threads')
    with pytest.raises(ArloError):
        AbstractUnit(obj_name='bad', n_jobs=-1)  # -1 is not supported (the ARLO reference says so)


def test_set_local_prng_and_update_verbosity():
    a = AbstractUnit(obj_name='a', seeder=2)
    b = AbstractUnit(obj_name='b', seeder=7)
    b.set_local_prng(new_seeder=2)
    assert b.seeder == 2
    assert a.local_prng.integers(1000, size=5).tolist() == b.local_prng.integers(1000, size=5).tolist()
    a.update_verbosity(new_verbosity=1)
    assert a.verbosity == 1 and a.logger.verbosity == 1


def test_save_and_load(tmp_path):
    unit = AbstractUnit(obj_name='saved_unit', checkpoint_log_path=str(tmp_path / 'ckpt'))
    unit.save()
    files = glob.glob(str(tmp_path / 'ckpt' / 'saved_unit*'))
    assert len(files) == 1  # name of the object plus the current time and date
    loaded_class_obj = load(pickled_file_path=os.path.abspath(files[0]))
    assert isinstance(loaded_class_obj, AbstractUnit) and loaded_class_obj.obj_name == 'saved_unit'
    # without checkpoint_log_path nothing is saved
    AbstractUnit(obj_name='not_saved').save()
    assert not glob.glob('not_saved*')
