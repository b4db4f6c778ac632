"""The families' structured forms of Ψ, α and Q are checked at build time against the linearize
engine's generic Lie derivatives of the same system: a wrong fast path is a build error."""

from __future__ import annotations

import pytest
from conftest import ROOT
from vsagen.errors import UserError
from vsagen.families import build_model, common, elastic, vsa
from vsagen.spec.schema import load_spec


def test_shipped_fast_paths_agree_with_the_engine():
    for name in ("planar2_elastic", "planar2_vsa", "planar2_vsa_second_order"):
        build_model(load_spec(ROOT / "models" / f"{name}.yaml"))  # raises on a disagreement


@pytest.mark.parametrize("family, model", [(elastic, "planar2_elastic"), (vsa, "planar2_vsa")])
def test_a_wrong_alpha_is_a_build_error(monkeypatch, family, model):
    exact = common.link_jerk_and_snap

    def slightly_wrong(*args):
        q3, alpha = exact(*args)
        return q3, alpha * (1 + 1e-6)
    monkeypatch.setattr(family, "link_jerk_and_snap", slightly_wrong)
    with pytest.raises(UserError, match="the structured alpha disagrees with the Lie-derivative form"):
        build_model(load_spec(ROOT / "models" / f"{model}.yaml"))


def test_a_wrong_decoupling_is_a_build_error(monkeypatch):
    exact = common.link_acceleration

    def wrong_factor(rd, q, dq, spring):
        mass, factor, ddq = exact(rd, q, dq, spring)
        class Scaled:  # right solves, a wrong M⁻¹ (the decoupling's)
            solve = staticmethod(factor.solve)

            def inverse(self):
                return 1.001 * factor.inverse()
        return mass, Scaled(), ddq
    monkeypatch.setattr(elastic, "link_acceleration", wrong_factor)
    with pytest.raises(UserError, match="the structured decoupling disagrees"):
        build_model(load_spec(ROOT / "models" / "planar2_elastic.yaml"))
