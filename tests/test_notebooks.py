"""The notebooks are part of the interface: each runs end to end in quick mode and prints real numbers.

Every notebook is executed with nbclient (a fresh kernel) from an empty temporary working directory, with
``MADREP_QUICK=1`` (the tiny budgets documented in each notebook's first cells) and ``MADREP_RUNS`` pointing at a
temporary folder. A cell error fails the test; so does a printed number outside its range.
"""
from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NUM = r"(-?\d+(?:\.\d+)?)"


def _execute(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run notebooks/NAME.ipynb in quick mode; return everything its cells printed to stdout."""
    cwd, runs = tmp_path / "cwd", tmp_path / "runs"
    cwd.mkdir()
    monkeypatch.setenv("MADREP_QUICK", "1")
    monkeypatch.setenv("MADREP_RUNS", str(runs))
    monkeypatch.delenv("MADREP_FULL", raising=False)
    monkeypatch.delenv("MADREP_MZ_RUNS", raising=False)  # hrl: train the Fig. 5.5 runs, do not read saved ones
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    # The one run-folder rule: everything under $MADREP_RUNS/<notebook>/quick, nothing in the working directory.
    assert list(cwd.iterdir()) == []
    assert [p.name for p in runs.iterdir()] == [name] and [p.name for p in (runs / name).iterdir()] == ["quick"]
    assert any((runs / name / "quick").iterdir())
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs
                   if o.output_type == "stream" and o.name == "stdout")


def test_goal_reaching_notebook(tmp_path, monkeypatch):
    out = _execute("goal_reaching", tmp_path, monkeypatch)
    assert out.startswith("quick {'emb': 300,")
    # Fig. 8.3: GridWorld40 (distance in cells) then FetchReach (in metres), Plan-Dist / GCSL / GCSL-TVP each.
    rows = re.findall(rf"^(Plan-Dist|GCSL|GCSL-TVP)\s+success {NUM}\s+final distance {NUM}( m)?", out, re.M)
    assert [r[0] for r in rows] == ["Plan-Dist", "GCSL", "GCSL-TVP"] * 2 and [r[3] for r in rows] == [""] * 3 + [" m"] * 3
    for _, success, dist, _ in rows:
        assert 0.0 <= float(success) <= 1.0 and float(dist) >= 0.0
    # Fig. 8.2: MountainCar returns of all five methods (shaping ran), each within an episode's range.
    rets = re.findall(rf"^(\S+)\s+mean return\s+{NUM}\s+\(dataset {NUM}\)", out, re.M)
    assert [r[0] for r in rets] == ["Plan-Dist", "GCSL", "GCSL-TVP", "DDQN", "DDQN-PR"]
    for _, ret, data in rets:
        assert -200.0 <= float(ret) <= 0.0 and -200.0 <= float(data) <= 0.0


def test_mad_embeddings_notebook(tmp_path, monkeypatch):
    out = _execute("mad_embeddings", tmp_path, monkeypatch)
    assert out.startswith("quick {'steps': 200, 'walks': 100}")
    fig71 = dict(re.findall(rf"^(keydoor-l1-2d|keydoor-default) \{{'eval_pearson': {NUM}", out, re.M))
    assert set(fig71) == {"keydoor-l1-2d", "keydoor-default"}
    assert float(fig71["keydoor-default"]) > 0.9  # the default embedding learns KeyDoorGridWorld's MAD even in 200 steps
    fig73 = re.findall(rf"final MSE {NUM}\s+Pearson {NUM}", out)
    assert len(fig73) == 2 and all(float(mse) >= 0.0 and -1.0 <= float(r) <= 1.0 for mse, r in fig73)
    assert float(fig73[1][0]) < float(fig73[0][0])  # default objective: lower MSE than the thesis Wide Norm objective


def test_partitions_notebook(tmp_path, monkeypatch):
    out = _execute("partitions", tmp_path, monkeypatch)
    assert out.startswith("quick {'steps': 200,")
    regions = [int(n) for n in re.findall(r"^n_regions\s+(\d+)", out, re.M)]
    # NineRooms0 compression, KeyDoor0 compression; the four-room centroid partition (threshold 4) from a
    # quick 200-step embedding: exact MAD gives 10 centroids on the same 100 walks
    assert regions[:2] == [9, 2] and 8 <= regions[2] <= 14, regions
    aris = [float(a) for a in re.findall(rf"^ari\s+{NUM}", out, re.M)]
    assert len(aris) == 3 and all(-1.0 <= a <= 1.0 for a in aris)
    curve = re.findall(rf"^\s+(50|200)\s+{NUM}\s+{NUM}", out, re.M)
    assert [c[0] for c in curve] == ["50", "200"] and all(0.0 <= float(c[1]) <= 1.0 for c in curve)
    # Fig. 7.2: learned-MAD centrality ranks KeyDoorGridWorld's states like the exact MAD does.
    rho = re.findall(rf"^spearman_vs_exact_closeness\s+{NUM}", out, re.M)
    assert len(rho) == 1 and float(rho[0]) > 0.9


def test_ogbench_pointmaze_notebook(tmp_path, monkeypatch):
    out = _execute("ogbench_pointmaze", tmp_path, monkeypatch)
    assert out.startswith("quick {'episodes': 20,")
    mad = re.findall(rf"^MAD at cell centres\s+pearson {NUM}\s+ratio_cv {NUM}", out, re.M)
    assert len(mad) == 1 and 0.9 < float(mad[0][0]) <= 1.0 and float(mad[0][1]) >= 0.0
    # the learned distance field to task 1's goal over the whole maze follows the corridors even after 300 steps
    field = re.findall(rf"^distance field\s+pearson vs cell BFS {NUM}\s+points (\d+)", out, re.M)
    assert len(field) == 1 and float(field[0][0]) > 0.9 and int(field[0][1]) > 1000
    success = re.findall(rf"^Plan-Dist (task1|mean)\s+success {NUM}", out, re.M)
    assert [s[0] for s in success] == ["task1", "mean"] and all(0.0 <= float(s[1]) <= 1.0 for s in success)
    assert re.search(r"^trajectories 2\s+reached \d", out, re.M)


def test_manipulation_notebook(tmp_path, monkeypatch):
    pytest.importorskip("ogbench")
    out = _execute("manipulation", tmp_path, monkeypatch)
    assert out.startswith("quick {'episodes': 2,")
    assert "$ madrep collect --env cube-single-play-v0 --policy ogbench --episodes 2 --max-steps 200 --seed 0" in out
    success = re.findall(rf"^GCSL (task1|mean)\s+success {NUM}", out, re.M)
    assert [s[0] for s in success] == ["task1", "mean"] and all(0.0 <= float(s[1]) <= 1.0 for s in success)
    # the executed episode: 200 steps unless reached, a frame every 10th step and the first and last
    ((ok, steps, frames),) = re.findall(r"^episode task1\s+success (\d)\s+steps (\d+)\s+frames (\d+)", out, re.M)
    assert (int(steps) < 200) == (ok == "1") and int(frames) == 1 + -(-int(steps) // 10)
    ((start, end, low),) = re.findall(rf"^distance task1\s+start {NUM}\s+end {NUM}\s+min {NUM}", out, re.M)
    assert 0.0 < float(low) <= min(float(start), float(end))


def test_hrl_notebook(tmp_path, monkeypatch):
    out = _execute("hrl", tmp_path, monkeypatch)
    assert out.startswith("quick {'seeds': 1,")
    rows = re.findall(rf"^(Fig\. \d\.\d): .*?\s(\S+)\s+steps_to_threshold\s+{NUM}\s+reached (\d)/(\d)\s+final_mean_return {NUM}", out, re.M)
    assert [(f, a) for f, a, *_ in rows] == [("Fig. 5.3", "invariant-hrl"), ("Fig. 5.3", "sil"), ("Fig. 6.6", "hrl"),
                                             ("Fig. 6.6", "ddqn-per"), ("Fig. 7.4", "skill-smdp"), ("Fig. 7.4", "q")]
    for _, _, steps, reached, seeds, final in rows:
        assert 0 < float(steps) <= 1500 and int(reached) <= int(seeds) == 1 and 0.0 <= float(final) <= 1.0
    assert len(re.findall(r"highest final return: \S", out)) == 3
    # Fig. 5.5: HRL-CO and HRL on Montezuma's first room, one 300-step seed each (no key at that budget)
    mz = re.findall(r"^(invariant-hrl-co|invariant-hrl)\s+key in (\d)/(\d) seeds; first key at \[(.*?)\]; .*budget (\d+) steps", out, re.M)
    assert [(a, k, n, b) for a, k, n, _, b in mz] == [("invariant-hrl-co", "0", "1", "300"), ("invariant-hrl", "0", "1", "300")]


@pytest.mark.parametrize("name", ["goal_reaching", "mad_embeddings", "partitions", "ogbench_pointmaze", "manipulation", "hrl"])
def test_notebook_run_folder_default_ignores_the_working_directory(name, tmp_path, monkeypatch):
    """Without MADREP_RUNS, runs go to <repo root>/runs/notebooks/<notebook>/<mode>, from any working directory."""
    monkeypatch.delenv("MADREP_RUNS", raising=False)
    monkeypatch.delenv("MADREP_FULL", raising=False)
    monkeypatch.setenv("MADREP_QUICK", "1")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    first = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code")
    nb.cells = nb.cells[: first + 1] + [nbformat.v4.new_code_cell("print(globals().get('ROOT') or RUNS)")]
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    printed = nb.cells[-1].outputs[0]["text"].strip()
    want = NOTEBOOKS.parent / "runs" / "notebooks" / name / "quick"
    assert Path(printed) == want and want.is_dir() and list(tmp_path.iterdir()) == []
