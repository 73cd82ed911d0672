"""The process's session holds every memo cache and piece of process state by name, and can empty the caches."""

import numpy as np

from arlo_dag.core.session import MemoDict, Session, current_session


def test_every_module_level_memo_is_held_by_the_session():
    import arlo_dag.engine.node_run  # noqa: F401  (imports the engine's modules)
    import arlo_dag.identity.hashing  # noqa: F401

    memos = current_session().memos()
    for name in ("identity.input_fingerprints.file_digests", "identity.code_identity.code_digests",
                 "engine.writer.state", "engine.lease.state", "engine.point_index.tally"):
        assert name in memos, sorted(memos)
    assert memos["engine.writer.state"] == "state"
    assert memos["identity.input_fingerprints.file_digests"] == "cache"


def test_clear_empties_caches_in_place_and_leaves_state():
    session = Session()
    cache = session.memo("t.cache", hits=0)
    state = session.memo("t.state", kind="state", pool="live")
    cache["k"], cache["hits"] = 1, 5
    state["extra"] = 2
    session.clear()
    assert cache == {"hits": 0} and session.memo("t.cache") is cache
    assert state == {"pool": "live", "extra": 2}
    assert session.sizes() == {"t.cache": 1, "t.state": 2}


def test_a_key_is_the_same_after_the_caches_are_cleared(tmp_path):
    from arlo_dag.identity import hash_value

    def f(x):
        return np.sum(x) + 1

    before = hash_value(f)
    current_session().clear()
    assert hash_value(f) == before
    assert isinstance(current_session().memo("identity.code_identity.code_digests"), MemoDict)
