import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.runner import initial_guess


def make_continuer(prob, ntst, ncol, free, corrector="newton", **settings):
    coll = Collocation(prob, ntst, ncol, free)
    cont = Continuer(
        coll, make_corrector(corrector, 1e-8, 8), Settings(free[0], **settings), prob.parameters
    )
    return cont, cont.start(
        initial_guess(coll, prob, cont.mesh), direction=np.sign(settings.get("ds", 1.0))
    )


@pytest.fixture
def continuer():
    return make_continuer


@pytest.fixture(autouse=True, scope="session")
def _compiled_functions_in_a_temporary_cache(tmp_path_factory):
    """Compiled models (``solver.compile``, the YAML runs' default) go to a cache of this
    session, not the user's ``~/.cache/rodcont``."""
    import os

    old = os.environ.get("RODCONT_CACHE")
    os.environ["RODCONT_CACHE"] = str(tmp_path_factory.mktemp("rodcont_cache"))
    yield
    if old is None:
        os.environ.pop("RODCONT_CACHE", None)
    else:
        os.environ["RODCONT_CACHE"] = old
