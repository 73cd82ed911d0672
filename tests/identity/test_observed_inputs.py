"""The observed-inputs catalogue: what a stage reads at run time, changed between two runs in fresh processes.

Each case is a user module (written to a temporary folder) whose block adds a number to the rewards,
obtained through one mechanism the static code walk alone cannot see: a file (JSON, YAML, CSV, NPZ, a
torch checkpoint, a path built at run time, a symlinked folder), an environment variable, a name looked
up by a computed string, a module-level ``__getattr__``, a module imported by name, a decorated helper,
a library patched at import time, a masked array, a dict's order, a package reinstalled under the same
version.  Every run is a fresh Python process against one store:

- **stale** cases change the input: the block's stage must miss and give what an uncached run gives;
- **neutral** cases make a change that cannot alter the output (a comment, a docstring, formatting, an
  unreached function, a touched file, an unread variable, an unrelated import, a folder that the import
  system lists gaining a file, the global random seed): every stage must hit.

The file and environment cases also run through a Dask worker.
"""

import base64
import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tests.helpers.offline_blocks import after_random_data, n_iterations, offline_block

TESTS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELPERS = os.path.join(TESTS, "helpers")  # on the driver's path, not tests/ itself: tests/stages would hide stages
DRIVER = os.path.join(HELPERS, "observed_driver.py")

BLOCK = '''\
import os
{imports}
from arlo_dag import BlockOutput, Capabilities, DataPreparation, stage

HERE = os.path.dirname(os.path.abspath(__file__))
{prelude}


def compute_shift():
    """What the block adds to every reward."""
{body}


@stage(version="1")
def case_stage(params, data, env, seed):
    return BlockOutput(obj_name=params["block_obj_name"], env=env,
                       train_data=data.copy_with(rewards=data.get_rewards() + float(compute_shift())))


class CaseBlock(DataPreparation):
    capabilities = Capabilities(online=False, offline=True)
    stage_function = staticmethod(case_stage)

    def default_algo_params(self):
        return {{}}
'''


class Case:
    """One catalogue entry: its files, how it changes between the runs, and what the cache must do."""

    def __init__(self, name, body, expect, imports="", prelude="", files=None, mutate=None, env_before=None,
                 env_after=None, seed_random=None, global_change=False):
        self.name, self.expect = name, expect
        self.global_change = global_change  # the change reaches every stage (a library patched for all)
        self.imports, self.prelude, self.body = imports, prelude, textwrap.indent(textwrap.dedent(body).strip(), "    ")
        self.files = files or {}
        self.mutate_fn = mutate
        self.env_before, self.env_after = env_before or {}, env_after if env_after is not None else (env_before or {})
        self.seed_random = seed_random

    def module_source(self):
        return BLOCK.format(imports=self.imports.format(case=self.name), prelude=self.prelude.format(case=self.name), body=self.body.format(
            case=self.name))

    def write(self, root):
        folder = os.path.join(root, self.name)
        os.makedirs(folder, exist_ok=True)
        for rel, content in self.files.items():
            path = os.path.join(folder, rel.format(case=self.name))
            os.makedirs(os.path.dirname(path), exist_ok=True)
            mode = "wb" if isinstance(content, bytes) else "w"
            with open(path, mode) as fh:
                fh.write(content.format(case=self.name) if isinstance(content, str) else content)
        with open(os.path.join(folder, f"case_block_{self.name}.py"), "w") as fh:
            fh.write(self.module_source())
        return folder

    def mutate(self, root):
        if self.mutate_fn is not None:
            self.mutate_fn(os.path.join(root, self.name), self)


def _edit(rel, old, new):
    """A mutation replacing ``old`` by ``new`` in the case's file ``rel`` (``{case}`` is the case name)."""
    def mutate(folder, case):
        path = os.path.join(folder, rel.format(case=case.name))
        with open(path) as fh:
            text = fh.read()
        assert old.format(case=case.name) in text, (path, old)
        with open(path, "w") as fh:
            fh.write(text.replace(old.format(case=case.name), new.format(case=case.name)))
    return mutate


def _write(rel, content):
    def mutate(folder, case):
        with open(os.path.join(folder, rel), "wb" if isinstance(content, bytes) else "w") as fh:
            fh.write(content)
    return mutate


def _touch(rel):
    def mutate(folder, case):
        path = os.path.join(folder, rel)
        st = os.stat(path)
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))
    return mutate


def _retarget(link, target):
    def mutate(folder, case):
        os.remove(os.path.join(folder, link))
        os.symlink(os.path.join(folder, target), os.path.join(folder, link))
    return mutate


def _make_symlink(link, target):
    def setup(folder):
        os.symlink(os.path.join(folder, target), os.path.join(folder, link))
    return setup


def _npz_bytes(value):
    import io

    buf = io.BytesIO()
    np.savez(buf, a=np.array([value]))
    return buf.getvalue()


def _torch_bytes(value):
    import io

    import torch

    buf = io.BytesIO()
    torch.save({"w": torch.tensor([value])}, buf)
    return buf.getvalue()


MODULE = "case_block_{case}.py"


def _decorated(name, body, imports, prelude, old="    return 1.0", new="    return 2.0"):
    """A stale case whose block calls a decorated helper: ``prelude`` defines it, and the change edits its body in
    the block's module (``old`` becomes ``new``)."""
    return Case(name, body, "miss", imports=imports, prelude=prelude, mutate=_edit(MODULE, old, new))

STALE = [
    Case("json_file", 'with open(os.path.join(HERE, "cfg.json")) as fh:\n    return json.load(fh)["shift"]', "miss",
         imports="import json", files={"cfg.json": '{{"shift": 1.0}}'}, mutate=_write("cfg.json", '{"shift": 2.5}')),
    Case("path_constant", "return json.loads(CFG.read_text())['shift']", "miss",  # a pathlib.Path that names it
         imports="import json\nimport pathlib", prelude='CFG = pathlib.Path(HERE) / "a.json"',
         files={"a.json": '{{"shift": 1.0}}', "b.json": '{{"shift": 4.0}}'},
         mutate=_edit(MODULE, '/ "a.json"', '/ "b.json"')),
    Case("yaml_file", 'with open(os.path.join(HERE, "cfg.yaml")) as fh:\n    return yaml.safe_load(fh)["shift"]', "miss",
         imports="import yaml", files={"cfg.yaml": "shift: 1.0\n"}, mutate=_write("cfg.yaml", "shift: 3.0\n")),
    Case("csv_file", 'return pd.read_csv(os.path.join(HERE, "t.csv"))["v"].sum()', "miss", imports="import pandas as pd",
         files={"t.csv": "v\n1.0\n2.0\n"}, mutate=_write("t.csv", "v\n1.0\n4.0\n")),
    Case("npz_file", 'return np.load(os.path.join(HERE, "a.npz"))["a"].sum()', "miss", imports="import numpy as np",
         files={"a.npz": _npz_bytes(1.0)}, mutate=_write("a.npz", _npz_bytes(2.0))),
    Case("checkpoint", 'return float(torch.load(os.path.join(HERE, "w.pt"))["w"].sum())', "miss", imports="import torch",
         files={"w.pt": _torch_bytes(1.0)}, mutate=_write("w.pt", _torch_bytes(5.0))),
    Case("runtime_path", 'name = "part" + str(len("ab")) + ".txt"\nwith open(os.path.join(HERE, "data", name)) as fh:\n'
                         '    return float(fh.read())', "miss",
         files={"data/part2.txt": "1.5"}, mutate=_write("data/part2.txt", "2.5")),
    Case("symlinked_folder", 'with open(os.path.join(HERE, "current", "value.txt")) as fh:\n    return float(fh.read())',
         "miss", files={"real_a/value.txt": "1.0", "real_b/value.txt": "3.0"},
         mutate=_retarget("current", "real_b")),
    Case("env_getitem", 'return float(os.environ["ARLOTEST_GETITEM"])', "miss",
         env_before={"ARLOTEST_GETITEM": "1.5"}, env_after={"ARLOTEST_GETITEM": "2.5"}),
    Case("env_get_unset_then_set", 'return float(os.environ.get("ARLOTEST_GET", "0"))', "miss",
         env_before={}, env_after={"ARLOTEST_GET": "4"}),
    Case("env_getenv", 'return float(os.getenv("ARLOTEST_GETENV", "0"))', "miss",
         env_before={"ARLOTEST_GETENV": "1"}, env_after={"ARLOTEST_GETENV": "7"}),
    Case("env_in", 'return 1.0 if "ARLOTEST_IN" in os.environ else 0.0', "miss",
         env_before={}, env_after={"ARLOTEST_IN": "x"}),
    Case("env_from_import", 'from os import environ\nreturn float(environ["ARLOTEST_FROM"])', "miss",
         env_before={"ARLOTEST_FROM": "1"}, env_after={"ARLOTEST_FROM": "2"}),
    Case("globals_computed", 'return globals()["SCALE_" + "ABC"[0]]', "miss", prelude="SCALE_A = 1.0",
         mutate=_edit(MODULE, "SCALE_A = 1.0", "SCALE_A = 2.0")),
    Case("getattr_computed", 'return getattr(helpers, "shift_" + "helper")()', "miss",
         prelude="import helpers_{case} as helpers",
         files={"helpers_{case}.py": "def shift_helper():\n    return 1.0\n"},
         mutate=_edit("helpers_{case}.py", "return 1.0", "return 2.0")),
    Case("module_getattr", "return helpers.SHIFT", "miss", prelude="import pep562_{case} as helpers",
         files={"pep562_{case}.py": "def __getattr__(name):\n    if name == 'SHIFT':\n        return 1.25\n"
                                    "    raise AttributeError(name)\n"},
         mutate=_edit("pep562_{case}.py", "return 1.25", "return 2.25")),
    Case("import_module_literal", 'return importlib.import_module("plugin_{case}").VALUE', "miss",
         imports="import importlib", files={"plugin_{case}.py": "VALUE = 1.0\n"},
         mutate=_edit("plugin_{case}.py", "VALUE = 1.0", "VALUE = 2.0")),
    Case("import_module_computed", 'return importlib.import_module("".join(["plugin_", "{case}"])).VALUE', "miss",
         imports="import importlib", files={"plugin_{case}.py": "VALUE = 1.0\n"},
         mutate=_edit("plugin_{case}.py", "VALUE = 1.0", "VALUE = 2.0")),
    _decorated("decorated_lru_cache", "return helper()", "import functools",
               "@functools.lru_cache(maxsize=None)\ndef helper():\n    return 1.0"),
    _decorated("decorated_wraps", "return helper()", "import functools",
               "def deco(f):\n    @functools.wraps(f)\n    def wrapper(*a):\n        return f(*a)\n    return wrapper\n\n\n"
               "@deco\ndef helper():\n    return 1.0"),
    _decorated("decorated_torch_no_grad", "return float(helper())", "import torch",
               "@torch.no_grad()\ndef helper():\n    return torch.tensor(1.0) * 2",
               old="torch.tensor(1.0) * 2", new="torch.tensor(1.0) * 3"),
    _decorated("decorated_singledispatch", 'return convert("a")', "import functools",
               "@functools.singledispatch\ndef convert(x):\n    return float(x)\n\n\n@convert.register(str)\n"
               "def _(x):\n    return 1.0"),
    Case("library_patched_at_import", "return statistics.fmean([0.5])", "miss",
         imports="import statistics\nimport patcher_{case}  # noqa: F401",
         files={"patcher_{case}.py": "import statistics\n\n\ndef my_fmean(xs):\n    return 1.0 + sum(xs)\n\n\n"
                                     "statistics.fmean = my_fmean\n"},
         mutate=_edit("patcher_{case}.py", "return 1.0 + sum(xs)", "return 2.0 + sum(xs)"), global_change=True),
    Case("masked_array_mask", "return float(MASKED.sum())", "miss", imports="import numpy as np",
         prelude="MASKED = np.ma.masked_array([1.0, 2.0], mask=[False, True])",
         mutate=_edit(MODULE, "mask=[False, True]", "mask=[False, False]")),
    Case("dict_insertion_order", "return list(WEIGHTS.values())[0]", "miss",
         prelude='WEIGHTS = {{"a": 1.0, "b": 2.0}}',
         mutate=_edit(MODULE, '{{"a": 1.0, "b": 2.0}}', '{{"b": 2.0, "a": 1.0}}')),
]

NEUTRAL = [
    Case("comment_edit", "# the first version of this comment\nreturn 1.0", "hit",
         mutate=_edit(MODULE, "the first version", "a reworded version")),
    Case("docstring_edit", "return 1.0", "hit",
         mutate=_edit(MODULE, "What the block adds to every reward.", "The shift added to each reward.")),
    Case("formatting_across_lines", "x = helper(1.0, 2.0)\nreturn x", "hit",
         prelude="def helper(a, b):\n    return a + b",
         mutate=_edit(MODULE, "x = helper(1.0, 2.0)", "x = helper(\n        1.0,\n        2.0,\n    )")),
    Case("unreached_function_edit", "return 1.0", "hit", prelude="def unused():\n    return 1",
         mutate=_edit(MODULE, "    return 1\n", "    return 2\n")),
    Case("file_touched", 'with open(os.path.join(HERE, "cfg.json")) as fh:\n    return json.load(fh)["shift"]', "hit",
         imports="import json", files={"cfg.json": '{{"shift": 1.0}}'}, mutate=_touch("cfg.json")),
    Case("unread_variable_changed", 'return float(os.environ.get("ARLOTEST_READ", "1"))', "hit",
         env_before={"ARLOTEST_READ": "2", "ARLOTEST_UNREAD": "a"},
         env_after={"ARLOTEST_READ": "2", "ARLOTEST_UNREAD": "b"}),
    Case("unrelated_import_added", "return 1.0", "hit",
         mutate=_edit(MODULE, "import os\n", "import os\nimport json  # noqa: F401\n")),
    Case("logger_level", 'LOG.debug("computing the shift")\nreturn 1.0', "hit", imports="import logging",
         prelude='LOG = logging.getLogger("observed.catalogue")',
         mutate=_edit(MODULE, 'LOG = logging.getLogger("observed.catalogue")',
                      'LOG = logging.getLogger("observed.catalogue")\nLOG.setLevel(logging.DEBUG)')),
    Case("folder_on_sys_path_gains_a_file",  # as a run's own output folder appears in the working folder
         'scratch = os.path.join(HERE, "plugins", "scratch.txt")\nif os.path.exists(scratch):\n    os.remove(scratch)\n'
         'with open(scratch, "w") as fh:  # the folder changes: the import system lists it again below\n'
         '    fh.write("x")\nimport tabnanny  # first imported here\nreturn 1.0 + 0 * len(tabnanny.__name__)', "hit",
         imports="import sys",
         prelude='sys.path.insert(0, os.path.join(HERE, "plugins"))', files={"plugins/readme.txt": "a"},
         mutate=_write("plugins/another.txt", "b")),
    Case("global_random_seeded_elsewhere", "return random.random() + np.random.random()", "hit",
         imports="import random\nimport numpy as np", seed_random=1),
]


def _run(store, root, cases, *, env_key, uncached=False, dask=False, extra_env=None):
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1",
           "PYTHONPATH": os.pathsep.join([HELPERS, os.path.dirname(TESTS), os.environ.get("PYTHONPATH", "")])}
    for name in [k for k in env if k.startswith("ARLOTEST_")]:
        del env[name]
    for case in cases:
        env.update(getattr(case, env_key))
    env.update(extra_env or {})
    seeds = {case.seed_random for case in cases if case.seed_random is not None}
    args = [sys.executable, DRIVER, str(store), str(root), *[c.name for c in cases]]
    if seeds:
        args += ["--seed-random", str(seeds.pop() + (1 if env_key == "env_after" else 0))]
    if uncached:
        args.append("--uncached")
    if dask:
        args.append("--dask")
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


# a file changed, then edited back (a third run and a fourth, in the test below, find the first two entries again)
EDITED_BACK = Case("edited_back", 'with open(os.path.join(HERE, "v.txt")) as fh:\n    return float(fh.read())', "miss",
                   files={"v.txt": "1.0"}, mutate=_write("v.txt", "2.0"))


def _catalogue(tmp_path, cases, dask=False, with_uncached=True):
    """Write the cases, run them (a fresh process), change them, run them again (another), and, with
    ``with_uncached``, once more without the store (a third): the three runs' results (the third None without)."""
    root = tmp_path / "cases"
    for case in cases:
        folder = case.write(str(root))
        if case.name == "symlinked_folder":
            _make_symlink("current", "real_a")(folder)
    store = tmp_path / "store"
    before = _run(store, root, cases, env_key="env_before", dask=dask)
    for case in cases:
        assert before[case.name]["statuses"][-1] == "miss", (case.name, before[case.name])
        case.mutate(str(root))
    after = _run(store, root, cases, env_key="env_after", dask=dask)
    uncached = _run(store, root, cases, env_key="env_after", uncached=True) if with_uncached else None
    return before, after, uncached


@pytest.fixture(scope="module")
def stale_catalogue(tmp_path_factory):
    """The stale cases' three runs (before, after, uncached), made once for this module's tests."""
    return _catalogue(tmp_path_factory.mktemp("stale"), STALE)


@pytest.fixture(scope="module")
def neutral_catalogue(tmp_path_factory):
    """The neutral cases' three runs with the file edited back among them (the cases a run holds can change a
    stage's key: a library patched, a folder put on the path); the folder is the edited-back test's to use after.

    Returns:
        (folder, before, after, uncached): the folder holding ``cases`` and ``store``, and the three runs' results.
    """
    folder = tmp_path_factory.mktemp("neutral")
    return (folder, *_catalogue(folder, NEUTRAL + [EDITED_BACK]))


@pytest.mark.slow
def test_stale_inputs_are_never_served_and_equal_an_uncached_run(stale_catalogue):
    before, after, uncached = stale_catalogue
    served_stale = [c.name for c in STALE
                    if after[c.name]["statuses"] != (["miss", "miss"] if c.global_change else ["hit", "miss"])]
    assert not served_stale, {n: after[n] for n in served_stale}
    for case in STALE:
        assert after[case.name]["result"] == uncached[case.name]["result"], case.name
        assert after[case.name]["result"] != before[case.name]["result"], case.name  # the change mattered


@pytest.mark.slow
def test_neutral_changes_still_hit(neutral_catalogue):
    _, before, after, uncached = neutral_catalogue
    needless = [c.name for c in NEUTRAL if after[c.name]["statuses"] != ["hit", "hit"]]
    assert not needless, {n: after[n] for n in needless}
    for case in NEUTRAL:
        assert after[case.name]["result"] == before[case.name]["result"] == uncached[case.name]["result"], case.name


@pytest.mark.slow
@pytest.mark.dask
def test_file_and_environment_cases_through_a_dask_worker(tmp_path, stale_catalogue, neutral_catalogue):
    """Two stale and two neutral cases through a Dask worker: their results equal the catalogues' uncached runs
    (the same files, changed alike, and the same variables)."""
    cases = [c for c in STALE if c.name in ("json_file", "env_getitem")] + \
            [c for c in NEUTRAL if c.name in ("file_touched", "unread_variable_changed")]
    uncached = {**stale_catalogue[2], **neutral_catalogue[3]}
    before, after, _ = _catalogue(tmp_path, cases, dask=True, with_uncached=False)
    for case in cases:
        want = ["hit", "miss"] if case.expect == "miss" else ["hit", "hit"]
        assert after[case.name]["statuses"] == want, (case.name, after[case.name])
        assert after[case.name]["result"] == uncached[case.name]["result"], case.name
    observed = before["json_file"]["observed"][-1]
    assert [o["kind"] for o in observed] == ["file"] and observed[0]["path"].endswith("cfg.json")


@pytest.mark.slow
def test_a_file_edited_back_finds_its_first_entry_again(neutral_catalogue):
    """The neutral catalogue's two runs read v.txt as 1.0, then 2.0; two more fresh processes, holding the same
    cases, read it edited back to 1.0, then to 2.0 again."""
    folder, before, after, _ = neutral_catalogue
    cases, root, store = NEUTRAL + [EDITED_BACK], folder / "cases", folder / "store"
    first, second = before["edited_back"], after["edited_back"]
    _write("v.txt", "1.0")(str(root / "edited_back"), EDITED_BACK)
    third = _run(store, root, cases, env_key="env_after")["edited_back"]
    _write("v.txt", "2.0")(str(root / "edited_back"), EDITED_BACK)
    fourth = _run(store, root, cases, env_key="env_after")["edited_back"]
    assert [first["statuses"][-1], second["statuses"][-1], third["statuses"][-1], fourth["statuses"][-1]] == \
        ["miss", "miss", "hit", "hit"]
    assert first["result"] == third["result"] != second["result"] == fourth["result"]
    assert "the file" in second["reasons"][-1] and "v.txt changed" in second["reasons"][-1]


def _fake_distribution(site, version_code):
    """A distribution ``fakepkg-obs`` 1.0 installed in ``site`` (a folder named site-packages), as pip leaves
    one: its package, and a dist-info folder with METADATA and a RECORD of its files' hashes."""
    pkg = site / "fakepkg_obs"
    info = site / "fakepkg_obs-1.0.dist-info"
    shutil.rmtree(info, ignore_errors=True)  # a reinstall replaces the dist-info folder
    pkg.mkdir(parents=True, exist_ok=True)
    source = f"def value():\n    return {version_code}\n"
    (pkg / "__init__.py").write_text(source)
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakepkg-obs\nVersion: 1.0\n")
    (info / "top_level.txt").write_text("fakepkg_obs\n")
    digest = base64.urlsafe_b64encode(hashlib.sha256(source.encode()).digest()).rstrip(b"=").decode()
    (info / "RECORD").write_text(f"fakepkg_obs/__init__.py,sha256={digest},{len(source)}\n"
                                 "fakepkg_obs-1.0.dist-info/METADATA,,\nfakepkg_obs-1.0.dist-info/RECORD,,\n")


@pytest.mark.slow
def test_a_package_reinstalled_with_other_code_under_the_same_version(tmp_path):
    site = tmp_path / "lib" / "site-packages"
    _fake_distribution(site, "1.0")
    case = Case("reinstalled", "return fakepkg_obs.value()", "miss", imports="import fakepkg_obs")
    root, store = tmp_path / "cases", tmp_path / "store"
    case.write(str(root))
    extra = {"PYTHONPATH": os.pathsep.join([str(site), HELPERS, os.path.dirname(TESTS)]),
             "ARLO_DAG_DIST_CACHE": str(tmp_path / "dist-cache")}
    first = _run(store, root, [case], env_key="env_before", extra_env=extra)["reinstalled"]
    again = _run(store, root, [case], env_key="env_before", extra_env=extra)["reinstalled"]
    _fake_distribution(site, "2.0")
    after = _run(store, root, [case], env_key="env_before", extra_env=extra)["reinstalled"]
    assert first["statuses"] == ["miss", "miss"] and again["statuses"] == ["hit", "hit"], (first, again)
    assert after["statuses"] == ["hit", "miss"], after
    assert after["result"] != first["result"]


# -- in one process ----------------------------------------------------------------------------------------------
def _in_process_pipeline(block_cls):
    return after_random_data(lambda metric: block_cls(eval_metric=metric, obj_name="blk", verbosity=0), "in_process")


def _shift_block(fn):
    from arlo_dag import BlockOutput, stage

    @stage(version="1")
    def shift(params, data, env, seed):
        return BlockOutput(obj_name=params["block_obj_name"], env=env,
                           train_data=data.copy_with(rewards=data.get_rewards() + float(fn())))

    return offline_block(shift)


def test_a_file_changed_while_the_stage_runs_is_not_stored(tmp_path, store):
    from stages import BaseCarOnHill

    path = tmp_path / "moving.txt"
    path.write_text("1.0")

    def read_then_rewrite():
        value = float(path.read_text())
        path.write_text("2.0")  # a stage must not do this; the engine must not store what it gave
        return value

    pipeline = _in_process_pipeline(_shift_block(read_then_rewrite))
    pipeline.learn(env=BaseCarOnHill(obj_name="car", verbosity=0), store=store, progress=False)
    record = pipeline.last_run.records[-1]
    # the stage wrote the file after reading it: the read is its own output's concern, not an input
    assert record.status in ("miss", "uncached")

    other = tmp_path / "other.txt"
    other.write_text("1.0")

    def read_while_someone_writes():
        value = float(other.read_text())
        subprocess.run([sys.executable, "-c", "import os, sys; open(sys.argv[1] + '.tmp', 'w').write('3.0'); "
                        "os.replace(sys.argv[1] + '.tmp', sys.argv[1])", str(other)], check=True)  # another process
        return value

    pipeline = _in_process_pipeline(_shift_block(read_while_someone_writes))
    pipeline.learn(env=BaseCarOnHill(obj_name="car", verbosity=0), store=store, progress=False)
    record = pipeline.last_run.records[-1]
    assert record.status == "uncached" and "changed while the stage ran" in record.reason, record


def test_what_a_stage_writes_itself_is_not_an_input(tmp_path, store):
    """A stage that writes a file atomically (a temporary file moved into place, as a tuning inside an
    automatic block writes its run directory), reads it back and lists its folder depends on none of them:
    its entry holds no such input, and a rerun hits although the folder and file have changed since."""
    from stages import BaseCarOnHill

    out = tmp_path / "out"

    def write_then_read():
        out.mkdir(exist_ok=True)
        with open(out / "result.json.tmp", "w") as fh:
            fh.write(str(len(list(out.iterdir()))))
        os.replace(out / "result.json.tmp", out / "result.json")
        return 0.0 * float((out / "result.json").read_text()) + 1.0

    pipeline = _in_process_pipeline(_shift_block(write_then_read))
    pipeline.learn(env=BaseCarOnHill(obj_name="car", verbosity=0), store=store, progress=False)
    record = pipeline.last_run.records[-1]
    assert record.status == "miss" and record.observed == [], record.observed
    (out / "another.txt").write_text("x")
    again = _in_process_pipeline(_shift_block(write_then_read))
    again.learn(env=BaseCarOnHill(obj_name="car", verbosity=0), store=store, progress=False)
    assert [r.status for r in again.last_run.records] == ["hit", "hit"]


def test_a_cached_property_filled_between_runs_is_neutral(store):
    import functools

    from stages import BaseCarOnHill

    class Config:
        def __init__(self):
            self.base = 1.5

        @functools.cached_property
        def doubled(self):
            return self.base * 2

    config = Config()
    block = _shift_block(lambda: config.base)
    env = BaseCarOnHill(obj_name="car", verbosity=0)
    pipeline = _in_process_pipeline(block)
    pipeline.learn(env=env, store=store, progress=False)
    assert config.doubled == 3.0  # fills the cache in the instance's __dict__
    pipeline = _in_process_pipeline(block)
    pipeline.learn(env=env, store=store, progress=False)
    assert [r.status for r in pipeline.last_run.records] == ["hit", "hit"]
    config.base = 2.5  # a real change still misses
    pipeline = _in_process_pipeline(block)
    pipeline.learn(env=env, store=store, progress=False)
    assert [r.status for r in pipeline.last_run.records] == ["hit", "miss"]


def test_recording_leaves_os_environ_as_it_was():
    from arlo_dag.identity.observed import Recording

    cls = type(os.environ)
    with Recording() as rec:
        assert type(os.environ) is not cls
        os.environ.get("ARLOTEST_PROBE")
    assert type(os.environ) is cls
    assert rec.env == {"ARLOTEST_PROBE": None}


@pytest.mark.parametrize("source, expected", [
    ("def f(name):\n    return getattr(helpers, name)\n", ("getattr", ("helpers",), None)),
    ("def f():\n    return getattr(helpers, 'x')\n", ("getattr", ("helpers",), "x")),
    ("def f(name):\n    return getattr(pkg.sub, name, None)\n", ("getattr", ("pkg", "sub"), None)),
    ("def f(name):\n    return globals()[name]\n", ("globals", None, None)),
    ("def f():\n    return globals()['X']\n", ("globals", None, "X")),
    ("def f():\n    return importlib.import_module('a.b')\n", ("import_module", None, "a.b")),
    ("def f():\n    return importlib.import_module(NAME)\n", ("import_module", None, ("global", "NAME"))),
    ("def f(x):\n    return importlib.import_module('p' + x)\n", ("import_module", None, None)),
    ("def f(x):\n    return eval(x)\n", ("eval", None, None)),
])
def test_dynamic_lookups_are_found_in_bytecode(source, expected):
    from arlo_dag.identity.code_identity import dynamic_lookups

    namespace = {}
    exec(compile(source, "<case>", "exec"), namespace)
    found = [tuple(d[:3]) for d in dynamic_lookups(namespace["f"].__code__)]
    assert found == [expected]


def test_explain_lists_the_inputs_read_and_names_the_one_that_changed(tmp_path, store):
    from arlo_dag.engine.explain import explain_plan, format_explanation
    from stages import BaseCarOnHill

    path = tmp_path / "shift.txt"
    path.write_text("1.0")
    block = _shift_block(lambda: float(path.read_text()))
    env = BaseCarOnHill(obj_name="car", verbosity=0)
    pipeline = _in_process_pipeline(block)
    pipeline.learn(env=env, store=store, progress=False)
    hit = explain_plan(_in_process_pipeline(block).plan(env=env), store, "in_process")
    assert [e.status for e in hit] == ["hit", "hit"]
    assert [i["path"] for i in hit[-1].observed] == [str(path)]
    assert f"read at run time: file {path}" in format_explanation(hit)
    path.write_text("2.0")
    miss = explain_plan(_in_process_pipeline(block).plan(env=env), store, "in_process")
    assert miss[-1].status == "miss" and miss[-1].reasons == [
        f"an input it read at run time changed: the file {path} changed"]


def test_explain_names_the_line_of_a_computed_lookup(store):
    import importlib

    from arlo_dag.engine.explain import explain_plan, format_explanation
    from stages import BaseCarOnHill

    def computed_import():
        return float(len(importlib.import_module("".join(["js", "on"])).__name__))

    pipeline = _in_process_pipeline(_shift_block(computed_import))
    plan = pipeline.plan(env=BaseCarOnHill(obj_name="car", verbosity=0))
    text = format_explanation(explain_plan(plan, store, "in_process"))
    assert "import_module(<computed name>)" in text and "computed_import" in text
    assert plan.nodes[-1].observe["all_user_modules"] is True


def test_a_budget_point_is_not_continued_from_once_a_file_it_read_changed(tmp_path, store, monkeypatch):
    from arlo_dag import BlockOutput, stage
    from arlo_dag.engine.continuation import offer_point, resume_point
    from stages import BaseCarOnHill

    monkeypatch.setenv("ARLO_DAG_POINT_EVERY", "1")  # store every point, however cheap to refit
    path = tmp_path / "scale.txt"
    path.write_text("1.0")

    @stage(version="1")
    def accumulate(params, data, env, seed, context=None):
        start = resume_point(context)
        k0, total = (start.value, start.state) if start is not None else (0, 0.0)
        scale = float(path.read_text())
        for k in range(k0 + 1, params["n_iterations"] + 1):
            total += scale
            offer_point(context, k, total)
        return BlockOutput(obj_name=params["block_obj_name"], env=env,
                           train_data=data.copy_with(rewards=data.get_rewards() * 0 + total))

    Accumulate = offline_block(accumulate, budget=True)
    env = BaseCarOnHill(obj_name="car", verbosity=0)

    def run(n):
        pipeline = after_random_data(lambda metric: Accumulate(eval_metric=metric, obj_name="acc", verbosity=0,
                                                               algo_params={"n_iterations": n_iterations(n)}), "budget")
        out = pipeline.learn(env=env, store=store, progress=False)
        return float(out.train_data.get_rewards()[0]), pipeline.last_run.records[-1]

    assert run(3)[0] == 3.0
    total, record = run(4)  # the file is unchanged: continues from the point at 3
    assert total == 4.0 and "continued from n_iterations=3" in record.reason, record
    path.write_text("2.0")
    total, record = run(5)  # the points were made with the old scale: none may be continued from
    assert total == 10.0 and "continued" not in record.reason, record
