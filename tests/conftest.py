import warnings

import pytest

import jaxdamper as jd  # noqa: F401  (enables x64)

# the XLA:CPU settings the `jaxdamper` command applies (the suite's speed depends on them), before
# any test computes, since XLA reads XLA_FLAGS once; on an unmeasured jaxlib the suite runs
# without them (slower), which is no test failure
with warnings.catch_warnings():
    warnings.simplefilter("ignore", jd.XlaCpuSettingsWarning)
    jd.configure_xla_cpu()

# pytest-xdist (`-n auto --dist loadgroup --no-loadscope-reorder` in pyproject's addopts): a test
# module runs whole on one worker, so that its tests share their compiled functions; the
# notebooks, each its own kernel, run one per group. The groups go out longest first
# (longest-processing-time order; xdist would otherwise order them by their number of tests) so
# that two workers finish together. Measured on a full run on 2 cores in this order (378 tests in
# 789 s, 1551 s of work): the modules below took 194, 158, 148, 248 (the six notebooks, 22 to 62
# s each), 134, 117 and 111 s, every other module under 65 s. (The order was first set from a run
# in xdist's own order: 373 tests in 1093 s, then 969 s in this order.)
_LONG_FIRST = ("test_gradients.py", "test_periodic.py", "test_beam.py", "test_notebooks.py", "test_exact.py",
               "test_status.py", "test_singular.py")


def pytest_collection_modifyitems(config, items):
    def module(item):
        return item.nodeid.split("::")[0].rsplit("/", 1)[-1]

    for item in items:
        group = item.nodeid if module(item) == "test_notebooks.py" else module(item)
        item.add_marker(pytest.mark.xdist_group(group))
    rank = {name: i for i, name in enumerate(_LONG_FIRST)}
    items.sort(key=lambda item: rank.get(module(item), len(rank)))  # stable: a module stays in order


@pytest.fixture(scope="session")
def ref5():
    """The reference scene over 5 periods: 21 contacts, well-conditioned impact sequence."""
    return jd.io.reference_scene(t1=5.0)


@pytest.fixture
def run_cli(capsys):
    """`run_cli(argv)`: the `jaxdamper` command run in this process (`cli.main`, no interpreter
    start and import per call), returning its exit status, stdout and stderr. The
    `python -m jaxdamper.cli` entry point has its own subprocess tests (tests/test_inputs.py,
    tests/test_reproduce.py)."""
    from jaxdamper import cli

    def run(argv):
        rc = cli.main(list(argv))
        out = capsys.readouterr()
        return rc, out.out, out.err

    return run


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_code():
    """Drop jax's compilation caches after each test module: the session otherwise keeps every
    compiled trajectory function alive, and the suite's peak memory grows with its length."""
    yield
    import jax

    jax.clear_caches()
