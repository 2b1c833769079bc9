import pytest

import jaxdamper as jd  # noqa: F401  (enables x64)



@pytest.fixture(scope="session")
def ref5():
    """The reference scene over 5 periods: 21 contacts, well-conditioned impact sequence."""
    return jd.io.reference_scene(t1=5.0)
