"""train_dynamics / load_dynamics / `madrep train-dynamics`: accuracy against a no-change baseline, the
recorded embedding identity, box actions, determinism and bad input."""
import json

import numpy as np
import pytest
import torch

from _goal_helpers import build
from madrep.cli import main
from madrep.data import load_dataset
from madrep.data.dataset import Dataset
from madrep.models.dynamics import FusedActionStep, TransitionModel, transition_loss, unroll
from madrep.load import load_dynamics, load_embedding
from madrep.train.dynamics import DynamicsConfig, multistep_errors, train_dynamics


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    return build(tmp_path_factory.getbasetemp() / "goal_runs")


def _json(p):
    return json.loads(p.read_text())


def test_dynamics_beats_no_change_baseline_and_records_identity(runs):
    s = _json(runs["dyn"] / "summary.json")
    for k in (1, 5, 10):
        assert s[f"val_mse_{k}"] < 0.5 * s[f"val_copy_mse_{k}"], (k, s)
    assert s["val_dist_1"] < 0.5  # under half an action of error one step ahead
    assert s["n_heldout_transitions"] > 0 and not s["heldout_is_train"]
    cfg = _json(runs["dyn"] / "config.json")
    emb_sha = _json(runs["emb"] / "summary.json")["weights_sha256"]
    assert cfg["embedding"]["weights_sha256"] == emb_sha
    assert cfg["embedding"]["path"] == str(runs["emb"].resolve())
    assert cfg["dataset"]["fingerprint"] == load_dataset(runs["data.hdf5"]).fingerprint()
    assert cfg["action_spec"] == {"discrete": True, "n": 4, "low": None, "high": None}


def test_loaded_model_reproduces_the_summary(runs):
    ds = load_dataset(runs["data.hdf5"])
    dyn, emb = load_dynamics(runs["dyn"]), load_embedding(runs["emb"])
    dyn.check_embedding(emb)
    Z = emb.embed_t(ds.observations)
    A = torch.as_tensor(ds.actions)
    errs = multistep_errors(dyn.model, emb, Z, A, ds, np.arange(ds.n_steps), (1, 5))
    assert errs["mse_1"] < 0.5 * errs["copy_mse_1"]
    # one step of the model equals the first step of an unroll
    z0 = Z[:8]
    feats = dyn.model.encode_action(A[:8])[:, None]
    assert torch.allclose(unroll(dyn.model, z0, feats)[:, 1], dyn.predict(z0, A[:8]), atol=1e-6)


@pytest.mark.parametrize("activation", ["relu", "silu"])
def test_fused_step_equals_model(activation):
    torch.manual_seed(0)
    m = TransitionModel(6, 3, False, (16, 16), activation, z_mean=torch.randn(6), z_std=torch.rand(6) + 0.5,
                        a_low=torch.tensor([-2.0, 0.0, -1.0]), a_high=torch.tensor([2.0, 1.0, 3.0]))
    torch.nn.init.normal_(m.out.weight)
    acts = torch.rand(5, 3) * torch.tensor([4.0, 1.0, 4.0]) - torch.tensor([2.0, 0.0, 1.0])
    fused = FusedActionStep(m, m.encode_action(acts))
    z, idx = torch.randn(40, 6), torch.randint(5, (40,))
    with torch.no_grad():
        assert torch.allclose(fused(z, idx), m(z, acts[idx]), atol=1e-5)
        out = torch.empty(40, 6)  # written in place, scratch buffers reused across calls of other sizes
        assert fused(z, idx, out=out) is out and torch.allclose(out, m(z, acts[idx]), atol=1e-5)
        assert torch.allclose(fused(z[:7], idx[:7]), m(z[:7], acts[idx[:7]]), atol=1e-5)
    assert float(transition_loss(z, z)) == 0.0


def _point_dataset(n_ep=60, T=20, seed=0):
    """A 2-D point mass on [0, 8]^2 moved by box actions a in [-1, 1]^2 (s' = clip(s + a))."""
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(n_ep):
        a = rng.uniform(-1, 1, size=(T, 2)).astype(np.float32)
        s = [rng.uniform(1, 7, size=2)]
        for t in range(T):
            s.append(np.clip(s[-1] + a[t], 0, 8))
        eps.append({"observations": np.array(s, np.float32), "actions": a, "rewards": np.zeros(T),
                    "terminations": np.zeros(T, bool), "truncations": np.r_[np.zeros(T - 1, bool), True]})
    return Dataset.from_episodes(eps)


def test_box_actions(runs, tmp_path):
    ds = _point_dataset()
    s = train_dynamics(ds, tmp_path / "dyn", DynamicsConfig(embedding=str(runs["emb"]), hidden=(64, 64), steps=300, lr=2e-3, log_every=300),
                       progress=False).read_summary()
    assert s["val_mse_1"] < 0.5 * s["val_copy_mse_1"]
    dyn = load_dynamics(tmp_path / "dyn")
    assert not dyn.action_spec.discrete and len(dyn.action_spec.low) == 2
    assert np.allclose(dyn.action_spec.low, ds.actions.min(0), atol=1e-6)


def test_cli_same_seed_same_weights_and_table(runs, tmp_path, capsys):
    shas = []
    for name in ("a", "b"):
        rc = main(["train-dynamics", str(runs["data.hdf5"]), "--embedding", str(runs["emb"]), "--out", str(tmp_path / name),
                   "--steps", "30", "--hidden", "32,32", "--seed", "3", "-q"])
        assert rc == 0
        shas.append(_json(tmp_path / name / "summary.json")["weights_sha256"])
    assert shas[0] == shas[1]
    out = capsys.readouterr().out
    assert "copy_mse" in out and out.count("\n 5 ") + out.count("\n5 ") >= 1


def test_cli_bad_input_is_one_line(runs, tmp_path, capsys):
    rc = main(["train-dynamics", str(runs["data.hdf5"]), "--embedding", str(runs["dyn"]), "--out", str(tmp_path / "x"), "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "expected a 'embedding' run" in err
    rc = main(["train-dynamics", str(tmp_path / "nope.hdf5"), "--embedding", str(runs["emb"]), "--out", str(tmp_path / "y")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "nope.hdf5" in err
    # tampered weights are refused by the loader
    bad = tmp_path / "dyn"
    import shutil

    shutil.copytree(runs["dyn"], bad)
    with open(bad / "model.safetensors", "r+b") as f:
        f.seek(-4, 2)
        f.write(b"\0\0\0\1")
    from madrep.errors import RunDirError

    with pytest.raises(RunDirError, match="sha256"):
        load_dynamics(bad)
