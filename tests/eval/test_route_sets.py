"""`semnav eval --route-set walkway`: references at least 90 % on preferred cells; the default set
unchanged."""

from __future__ import annotations

import pytest

from semnav.config import load_config
from semnav.eval.episodes import switch_rates
from semnav.eval.metrics import executed_path_traversability
from semnav.eval.routes import ROUTE_SETS, load_world, make_routes
from semnav.sim.classes import ClassTable


def test_walkway_routes_keep_to_preferred_cells_and_the_default_set_is_unchanged() -> None:
    cfg = load_config()
    table = ClassTable(cfg.sim)
    walk = make_routes(cfg, 2, route_set="walkway")
    for r in walk:
        ept = executed_path_traversability(r.reference, load_world(cfg, r), table)
        assert ept == pytest.approx(r.reference_ept) and ept >= ROUTE_SETS["walkway"] == 0.9, r.name
    default = make_routes(cfg, 2)
    assert [r.to_json() for r in default] == [r.to_json() for r in make_routes(cfg, 2, route_set="default")]
    assert any(r.reference_ept < 0.9 for r in make_routes(cfg, 4)), "the default set keeps any route"
    with pytest.raises(ValueError, match="route set"):
        make_routes(cfg, 1, route_set="grass")


def test_switches_per_100m() -> None:
    r = switch_rates(30, 12, 200.0)
    assert r == {"reeval_switches": 12, "switches_per_100m": 15.0, "reeval_switches_per_100m": 6.0}
