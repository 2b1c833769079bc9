"""What the suite compiles, test by test: a pytest plugin that `tests/conftest.py` loads when
`JAXDAMPER_COMPILE_LOG` names a folder (`JAXDAMPER_COMPILE_LOG=DIR python -m pytest`).

Each XLA compilation in a test's process (the notebooks' kernels and subprocess tests are
other processes and are not seen) is recorded as the test that ran it, the jitted function's
name, a fingerprint of its StableHLO (numbers of 6 digits or more and hex addresses masked, so
that the same program compiled twice, for instance after `jax.clear_caches`, has the same
fingerprint), the seconds XLA took and the program's size in characters. Each worker writes
`DIR/compiles_<worker>.json` at the end of the session; `python experiments/suite_compiles.py
DIR` summarises them.

It wraps `jax._src.compiler.compile_or_get_cached`, a private function: a diagnostic, off by
default, that fails loudly (at import) where a jax release renames it."""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from pathlib import Path

import pytest
from jax._src import compiler

_MASK = re.compile(r"\b\d{6,}\b|0x[0-9a-f]+")


class CompileLog:
    def __init__(self, folder):
        self.folder = Path(folder)
        self.rows = []
        self.test = None
        original = compiler.compile_or_get_cached

        def logged(backend, computation, *args, **kwargs):
            t = time.perf_counter()
            out = original(backend, computation, *args, **kwargs)
            seconds = time.perf_counter() - t
            text = computation.operation.get_asm(large_elements_limit=20)
            self.rows.append({
                "test": self.test,
                "name": str(computation.operation.attributes["sym_name"]).strip('"'),
                "fingerprint": hashlib.sha1(_MASK.sub("N", text).encode()).hexdigest()[:16],
                "seconds": seconds,
                "size": len(text),
            })
            return out

        compiler.compile_or_get_cached = logged  # pxla calls it as an attribute of this module

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.test = item.nodeid  # fixtures' compilations count to the test that set them up
        yield

    def pytest_sessionfinish(self, session):
        self.folder.mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        (self.folder / f"compiles_{worker}.json").write_text(json.dumps(self.rows))
