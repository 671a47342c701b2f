import pytest
from scipy.stats import chi2

from pgnss_graph.gnss.stats import chi2_isf, chi2_sf


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 8, 13, 30, 61])
@pytest.mark.parametrize("p", [1e-5, 1e-3, 0.01, 0.05, 0.5])
def test_chi2_quantiles_match_scipy(dof, p):
    assert chi2_isf(p, dof) == pytest.approx(chi2.isf(p, dof), rel=1e-8)


@pytest.mark.parametrize("dof", [1, 2, 7, 20])
def test_chi2_survival_matches_scipy(dof):
    for x in (0.1, 1.0, 5.0, 25.0):
        assert chi2_sf(x, dof) == pytest.approx(chi2.sf(x, dof), rel=1e-9, abs=1e-15)


def test_chi2_isf_rejects_bad_arguments():
    with pytest.raises(ValueError):
        chi2_isf(0.0, 3)
    with pytest.raises(ValueError):
        chi2_isf(0.1, 0)
