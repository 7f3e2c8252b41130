"""CI regression check of tracking error (see bpfsim/regression.py for the tolerance and
how to refresh the baseline: tools/run python tools/regress_baseline.py)."""

import pytest

from bpfsim import regression

pytestmark = pytest.mark.osmesa


@pytest.fixture(scope="module")
def check_dir(tmp_path_factory, small_models):
    d = tmp_path_factory.mktemp("regress")
    return d, small_models


def test_tracking_error_matches_the_committed_baseline(regress_seq, check_dir):
    out, models = check_dir
    results = regression.run_check(regress_seq, out / "ok", models=models)
    problems = regression.compare(results, regression.load_baseline())
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("broken", [{"layers": 1}, {"terms": ("edge",)}],
                         ids=["annealing-off", "silhouette-term-dropped"])
def test_the_check_bites_on_a_broken_setting(regress_seq, check_dir, broken):
    out, models = check_dir
    results = regression.run_check(regress_seq, out / "broken", models=models, **broken)
    assert regression.compare(results, regression.load_baseline()), \
        f"the regression check did not notice {broken}: {results}"
