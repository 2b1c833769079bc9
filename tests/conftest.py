import os
import warnings

# The suite compiles with XLA's optimisations mostly off (jax's `jax_disable_most_optimizations`:
# LLVM at level 0, XLA's default is 3, and no expensive LLVM passes). Its time is mostly XLA:CPU's
# compile, of which LLVM's code generation is the larger part. Measured on 2 cores, one process a
# module: tests/test_singular.py 79 -> 57 s, tests/test_exact.py 97 -> 71 s. The programs run about
# 8x slower (scene 1's RMS objective: 0.73 -> 6.2 ms; its first call 4.4 -> 3.4 s), so the
# modules that run a program many times are marked `xla_optimised` and compile as users' programs are
# (the fixture below). Results differ between the settings at round-off only (XLA:CPU enables no
# fast-math at either), which every tolerance allows; bit-for-bit comparisons are kept within one
# setting (the fixture). Set before jax is imported: the notebooks'
# kernels and the subprocess tests inherit it. `JAX_DISABLE_MOST_OPTIMIZATIONS=0` runs the whole
# suite fully optimised.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import pytest  # noqa: E402

import jaxdamper as jd  # noqa: E402  (enables x64)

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
# that two workers finish together. Measured on a full run on 2 cores in this order (381 tests in
# 531 s, 1043 s of work): the modules below took 151, 161 (the six notebooks, 12 to 40 s each),
# 119, 73, 76, 64, 66 and 45 s, every other module under 45 s.
_LONG_FIRST = ("test_periodic.py", "test_notebooks.py", "test_gradients.py", "test_exact.py", "test_beam.py",
               "test_status.py", "test_singular.py", "test_stability.py")


def pytest_collection_modifyitems(config, items):
    def module(item):
        return item.nodeid.split("::")[0].rsplit("/", 1)[-1]

    for item in items:
        group = item.nodeid if module(item) == "test_notebooks.py" else module(item)
        item.add_marker(pytest.mark.xdist_group(group))
    rank = {name: i for i, name in enumerate(_LONG_FIRST)}
    items.sort(key=lambda item: rank.get(module(item), len(rank)))  # stable: a module stays in order


def pytest_configure(config):
    folder = os.environ.get("JAXDAMPER_COMPILE_LOG")
    if folder:  # what each test compiles (tests/_compile_log.py)
        from _compile_log import CompileLog

        config.pluginmanager.register(CompileLog(folder), "jaxdamper_compile_log")


_SUITE_SETTING = None  # the suite's `jax_disable_most_optimizations`, read at the first test


@pytest.fixture(autouse=True)
def _xla_optimised(request):
    """Tests marked `xla_optimised` compile with XLA's optimisations on (see the top of this
    file): they run their programs many times (a frequency response's shooting solves, a
    minimax), which at the suite's setting costs more than the compile saves. jit's caches are
    keyed without the XLA settings, and programs compiled at the two settings differ at
    round-off (6e-15 relative, measured), which a bit-for-bit comparison sees: the caches are
    cleared wherever the setting changes from one test to the next, so that no test runs code
    compiled at both."""
    import jax

    global _SUITE_SETTING
    if _SUITE_SETTING is None:
        _SUITE_SETTING = jax.config.read("jax_disable_most_optimizations")
    want = _SUITE_SETTING and request.node.get_closest_marker("xla_optimised") is None
    if jax.config.read("jax_disable_most_optimizations") != want:
        jax.clear_caches()
        jax.config.update("jax_disable_most_optimizations", want)
    yield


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
