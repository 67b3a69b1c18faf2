"""The objective registry and every loss against values computed by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from madrep.errors import BadInput
from madrep.losses import loss_graph, loss_thesis_ch7, loss_thesis_ch8, penalty_one_step, qrl_objective
from madrep.train.objectives import OBJECTIVES, Objective, canonical, objective_names, register


def t(*x):
    return torch.tensor(x, dtype=torch.float32)


def test_loss_thesis_ch8_by_hand():
    # pairs: (d, d_TD) = (3, 2): (1/4)*1 + (1/4)*1 = 0.5;  (1, 4): (1/16)*9 + 0 = 0.5625
    loss, viol = loss_thesis_ch8(t(3.0, 1.0), t(2.0, 4.0))
    assert loss.item() == pytest.approx((0.5 + 0.5625) / 2)
    assert viol.tolist() == pytest.approx([0.5, 0.0])  # max(0, d - d_TD) / d_TD
    weighted, _ = loss_thesis_ch8(t(3.0, 1.0), t(2.0, 4.0), t(2.0, 0.0))
    assert weighted.item() == pytest.approx(2 * 0.5 / 2)


def test_loss_thesis_ch7_by_hand():
    # gamma^d_TD (d - d_TD)^2: 0.5^1 * (2-1)^2 = 0.5, 0.5^2 * (1-2)^2 = 0.25 -> mean 0.375
    # one-step penalty max(0, d - 1)^2 on steps (1.5, 0.5): (0.25 + 0) / 2 = 0.125
    loss = loss_thesis_ch7(t(2.0, 1.0), t(1.0, 2.0), t(1.5, 0.5), gamma=0.5)
    assert loss.item() == pytest.approx(0.375 + 0.125)
    assert penalty_one_step(t(3.0, 1.0)).item() == pytest.approx(2.0)


def test_loss_graph_by_hand():
    # finite t = 2, d = 4: (4-2)^2 / 2 = 2;  t = 0, d = 0.5: d^2 = 0.25;  no path, d = 1, d_far = 5: (5-1)^2/5 = 3.2
    loss = loss_graph(t(4.0, 0.5, 1.0), t(2.0, 0.0, math.inf), d_far=5.0)
    assert loss.item() == pytest.approx((2.0 + 0.25 + 3.2) / 3)
    # power 2: (4-2)^2 / 2^2 = 1
    assert loss_graph(t(4.0), t(2.0), d_far=5.0, power=2.0).item() == pytest.approx(1.0)


def test_qrl_objective_by_hand():
    d_rand, d_step = t(1.0, 3.0), t(1.5, 0.5)
    lam = torch.zeros((), requires_grad=True)  # softplus(0) = ln 2
    loss, lam_loss, viol = qrl_objective(d_rand, d_step, lam, eps=0.1, offset=2.0, beta=1.0)
    spread = (math.log1p(math.exp(1.0)) + math.log1p(math.exp(-1.0))) / 2  # softplus(offset - d)
    assert viol.item() == pytest.approx(0.125)  # mean max(0, d - 1)^2
    assert loss.item() == pytest.approx(spread + math.log(2) * 0.125, rel=1e-6)
    assert lam_loss.item() == pytest.approx(-math.log(2) * (0.125 - 0.01), rel=1e-6)


def test_registry_names_aliases_and_defaults():
    assert {"graph", "qrl", "td-regression", "td-discounted"} <= set(OBJECTIVES)
    assert canonical("thesis-ch8") == ("td-regression", {})
    assert canonical("thesis-ch7-wide") == ("td-discounted", {"head": "widenorm"})
    assert OBJECTIVES["td-regression"].default_lr == 5e-4 and OBJECTIVES["graph"].default_lr == 3e-3
    assert OBJECTIVES["td-regression"].default_head == "l1" and OBJECTIVES["graph"].default_head == "maxmean"
    with pytest.raises(BadInput, match="unknown 'nope'"):
        canonical("nope")


def test_a_new_objective_is_one_class(tmp_path):
    """Registering a class is all it takes for train_embedding to use it."""
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.data.samplers import PairSampler
    from madrep.envs import worlds
    from madrep.envs.grid import GridSpec, GridWorld
    from madrep.train import EmbeddingConfig, train_embedding

    @register
    class Plain(Objective):
        name = "test-plain-td"

        def setup(self, net):
            self.pairs = PairSampler(self.dataset, self.rng)
            return {"plain_setup": True}

        def loss(self, model, batch, step):
            pb = self.pairs.sample(batch)
            d = model.dist(pb.i, pb.j)
            return (d - torch.as_tensor(pb.d_td, dtype=torch.float32)).square().mean(), {"plain": 1.0}

    try:
        assert "test-plain-td" in objective_names()
        ds = grid_random_walks(GridWorld(GridSpec(layout=worlds.open_layout(6, 6), max_steps=20), random_start=True, goal=None), 20, seed=0)
        run = train_embedding(ds, tmp_path / "r", EmbeddingConfig(objective="test-plain-td", steps=30, eval_every=10), progress=False)
        s = run.read_summary()
        assert s["objective"] == "test-plain-td" and s["plain_setup"] is True and np.isfinite(s["final_loss"])
        assert [float(r["plain"]) for r in run.read_metrics()] == [1.0, 1.0, 1.0]
    finally:
        OBJECTIVES.pop("test-plain-td")
