"""train-agent per agent: which agents each option applies to (held against the fields each agent's code
reads), the refusal of an option given for another agent, --help panels, and ``--preset thesis`` held
value by value against the thesis' tables."""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from madrep.agents.configs import AGENTS, AgentConfig, applies, help_panel
from madrep.agents.presets import preset_config, thesis_preset

FIELDS = {f.name: f for f in dataclasses.fields(AgentConfig)}


def declared(agent: str) -> set[str]:
    return {name for name in FIELDS if applies(name, agent)}


# ------------------------------------------------------------------ applicability = what the agent's code reads
def _fields_read(agent: str, env_id: str, env_kwargs: dict, tmp_path: Path, **fields) -> set[str]:
    """The AgentConfig fields read while ``agent`` trains (train_agent and the agent's modules; not the
    config's own checks and records: madrep.config, dataclasses.asdict, set_for_another_agent)."""
    from madrep.train.agent import train_agent

    read: set[str] = set()
    names = set(FIELDS)

    class Tracked(AgentConfig):
        def __getattribute__(self, name):
            frame = sys._getframe(1)
            if (name in names and frame.f_code.co_name != "set_for_another_agent"
                    and not frame.f_globals.get("__name__", "").startswith(("dataclasses", "madrep.config"))):
                read.add(name)
            return object.__getattribute__(self, name)

    train_agent(env_id, tmp_path / agent, Tracked(agent=agent, steps=600, **fields), env_kwargs=env_kwargs)
    return read


RUNS = {  # each agent on a world where its branches run: transfer phases, options, a controllability bonus
    "q": ("madrep/NineRooms2-v0", {}, {}),
    "ddqn-per": ("madrep/NineRooms2-v0", {}, {}),
    "hrl": ("madrep/NineRooms2-v0", {}, {"partition": "known"}),
    "hrl-transfer": ("madrep/NineRooms2-v0", {}, {"partition": "known", "pretrain_steps": 200, "transfer": "madrep/NineRooms1-v0",
                                                  "task_steps": 200}),
    "skill-smdp": ("madrep/EmptyGridWorld-v0", {}, {}),
    "sil": ("madrep/KeyDoorTreasure1-v0", {}, {}),
    "sil-exp": ("madrep/KeyDoorTreasure1-v0", {}, {"transfer": "madrep/KeyDoorTreasure2-v0", "task_steps": 300}),
    "invariant-hrl": ("madrep/KeyDoorTreasure1-v0", {"sparse": True}, {"transfer": "madrep/KeyDoorTreasure2-v0", "task_steps": 300,
                                                                       "controllability": True}),
}
# read only on a branch a 600-step run does not reach: (field, the module line that reads it)
LATER = {
    "sil": {"sil_batch": ("madrep/agents/sil.py", "self.cfg.sil_batch")},  # the first SIL update of a stored success
    "skill-smdp": {"option_steps": ("madrep/agents/skill_smdp.py", "cfg.option_steps")},  # the first option run
    "invariant-hrl": {"inv_rho_end": ("madrep/agents/hrl/invariant.py", "self.cfg.inv_rho_end")},  # an episode ending before K options
    # cli=False switches that the code reads, recorded and the preset name: no agent's code reads them
}
RECORDS = {"preset"}  # the preset a config was built from: recorded in config.json, read by no agent


@pytest.mark.parametrize("agent", AGENTS)
def test_each_option_applies_to_exactly_the_agents_whose_code_reads_it(agent, tmp_path):
    import madrep

    env_id, env_kwargs, fields = RUNS[agent]
    read = _fields_read(agent, env_id, env_kwargs, tmp_path, **fields)
    later = LATER.get(agent, {})
    root = Path(madrep.__file__).parent.parent
    for name, (module, text) in later.items():
        assert text in (root / module).read_text(), (name, module)
    assert read <= declared(agent), f"{agent} reads {sorted(read - declared(agent))} but they are not declared for it"
    assert declared(agent) - RECORDS == read | set(later), f"{agent} is declared for {sorted(declared(agent) - RECORDS - read - set(later))}"


def test_applicability_of_a_few_options():
    assert FIELDS["smdp_ties"].metadata["agents"] == ("skill-smdp",)
    assert FIELDS["partition"].metadata["agents"] == ("hrl", "hrl-transfer")
    assert FIELDS["sil_updates"].metadata["agents"] == ("sil", "sil-exp")  # invariant-hrl's workers: --inv-sil-updates
    assert FIELDS["steps"].metadata["agents"] == AGENTS
    assert FIELDS["eps_min"].metadata["help"].startswith("q, skill-smdp, hrl, hrl-transfer, ddqn-per: ")
    assert FIELDS["steps"].metadata["help"].startswith("Environment steps")


# ------------------------------------------------------------------ the command line
def _err(capsys, argv: list[str]) -> str:
    from madrep.cli import main

    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("agent, option, value, owners", [
    ("hrl", "--smdp-ties", "visits", "skill-smdp"),
    ("q", "--partition", "known", "hrl, hrl-transfer"),
    ("sil", "--transfer", "madrep/KeyDoorTreasure1-v0", "hrl-transfer, sil-exp, invariant-hrl"),
    ("invariant-hrl", "--sil-updates", "2", "sil, sil-exp"),
    ("ddqn-per", "--manager-ties", "random", "hrl, hrl-transfer, invariant-hrl"),
    ("skill-smdp", "--input-bins", "none", "hrl, hrl-transfer, ddqn-per, sil, sil-exp, invariant-hrl"),
])
def test_an_option_of_another_agent_is_refused_and_nothing_is_written(agent, option, value, owners, tmp_path, capsys):
    out = tmp_path / "x"
    line = _err(capsys, ["train-agent", "--agent", agent, option, value, "--env", "madrep/NineRooms2-v0", "--steps", "50", "--out", str(out)])
    assert line == f"madrep: error: {option} does not apply to --agent {agent} (it is an option of {owners})"
    assert not out.exists()


def test_the_default_agent_is_hrl_for_the_refusal(tmp_path, capsys):
    line = _err(capsys, ["train-agent", "--cell", "3", "--env", "madrep/NineRooms2-v0", "--out", str(tmp_path / "x")])
    assert line == "madrep: error: --cell does not apply to --agent hrl (it is an option of invariant-hrl)"


def test_implementation_switches_are_not_options(tmp_path, capsys):
    for flag in ("--worker-stack", "--worker-obs-table"):
        line = _err(capsys, ["train-agent", "--agent", "hrl", flag, "--env", "madrep/NineRooms2-v0", "--out", str(tmp_path / "x")])
        assert f"No such option: {flag}" in line


def test_help_panels_follow_the_agents():
    import typer.main

    from madrep.cli import app

    cmd = typer.main.get_command(app).commands["train-agent"]
    panel = {p.name: p.rich_help_panel for p in cmd.params}
    assert panel["smdp_ties"] == "skill-smdp (ch. 7)"
    assert panel["cell"] == "invariant-hrl (ch. 5)"
    assert panel["manager_eps_per"] == panel["partition"] == "hrl, hrl-transfer: manager (ch. 6, Alg. 6.1)"
    assert panel["pretrain_env"] == "hrl-transfer (§6.2.3)"
    assert panel["sil_lr"] == panel["count_beta"] == "SIL: sil, sil-exp, the invariant-hrl workers (Table 5.1)"
    assert panel["batch_size"] == panel["lr"] == "DDQN-PER: the hrl workers, ddqn-per, the skill-smdp options (Table 6.1)"
    assert panel["steps"] == panel["seed"] == panel["preset"] == "Options"  # typer's own, beside --env and --out
    assert panel["hidden"] == panel["eps_min"] == panel["task_steps"] == panel["manager_ties"] == "Shared by several agents"
    for name, f in FIELDS.items():  # every option in a panel whose title agrees with its agents
        if f.metadata["cli"]:
            assert panel[name] == help_panel(f.metadata["agents"])


# ------------------------------------------------------------------ --preset thesis against the thesis' tables
# Rows quoted from the thesis (Table 6.1's scan garbles some words: "Noural Notwork", "E-Greedy"), with the
# AgentConfig field each sets and its value.
TABLE_6_1 = [  # "Table 6.1: Hyperparameters used to train HRL and HRL-Transfer agents."
    ("FC1(32) / FC2(32)", "hidden", (32, 32)),
    ("Learning rate\t0.001", "lr", 0.001),
    ("E-Greedy decay\t0.9998", "worker_eps_decay", 0.9998),
    ("Batch size\t100", "batch_size", 100),
    ("Target network\t0.05 / poliak update", "tau", 0.05),
    ("Discount Factor\t0.95", "gamma", 0.95),
    ("Replay buffer size\t$5 * 10^5$", "buffer_size", 500_000),
    ("Exponent for prioritization\t0.6", "per_alpha", 0.6),
    ("Bias Correction\t0.1", "per_beta", 0.1),
]
TABLE_6_1_MANAGER = [  # Table 6.1, "Manager Hyperparameters"
    ("E-Exploration to learn the model\t0.995", "manager_eps_decay", 0.995),
    ("Discount Factor\t0.95", "manager_gamma", 0.95),
]
TABLE_6_2_SIL = [  # "Table 6.2: Hyperparameters used to train SIL and DQN-PER agents." ("DQN-PER: Same as Worker")
    ("Architecture\tSame as worker", "hidden", (32, 32)),
    ("Discount Factor\t0.95", "gamma", 0.95),
    ("Exponent for prioritization\t0.6", "per_alpha", 0.6),
    ("Bias Correction\t0.1", "per_beta", 0.1),
]
TABLE_5_1 = [  # "Table 5.1: Hyperparameters used in the experiments."
    ("Architecture\t- FC(64) - FC(64)", "hidden", (64, 64)),
    ("Learning rate\t0.0007", "sil_lr", 0.0007),
    ("N steps per iteration\t6", "sil_n_steps", 6),
    ("Entropy reg ( $\\alpha$ )\t0.01", "sil_entropy", 0.01),
    ("SIL update per iteartion $(M)$\tSIL: 4, HRL: [1, 4]", "sil_updates", 4),
    ("SIL update per iteartion $(M)$\tSIL: 4, HRL: [1, 4]", "inv_sil_updates", 4),
    ("SIL batch size\t512", "sil_batch", 512),
    ("SIL value loss weight ( $\\beta^{sil}$ )\t0.01", "sil_value_weight", 0.01),
    ("Replay buffer size\t$10^{4}$", "sil_buffer", 10_000),
    ("Exponent for prioritization\t0.6", "per_alpha", 0.6),
    ("Bias correction, prioritized replay\t0.4", "per_beta", 0.4),
    ("Manager $\\epsilon$ -greedy\t[0.05,  0.005]", "inv_eps", (0.05, 0.005)),
    ("Count exploration $\\beta$\t0.2", "count_beta", 0.2),
]
SECTION_7_4 = [("epsilon_decay = 0.9995 updated at each step as epsilon = epsilon * epsilon_decay", "eps_decay", 0.9995)]
# the thesis' algorithm where madrep adds to it: no radial-basis inputs, random ties, Algorithm 7.1 and eq. 7.14 as written
ALGORITHM = {"input_bins": 0, "option_bins": 0, "manager_ties": "random", "smdp_ties": "random",
             "option_goal": "region", "q_replay": 0, "threshold_unit": "learned", "train_every": 1, "inv_sil_returns": "bonus"}


def _rows(*tables) -> dict:
    out: dict = {}
    for table in tables:
        out.update({field: value for _, field, value in table})
    return out


@pytest.mark.parametrize("agent, env_id, rows", [
    ("q", "madrep/EmptyGridWorld-v0", _rows(SECTION_7_4)),
    ("skill-smdp", "madrep/KeyDoorGridWorld-v0", _rows(SECTION_7_4)),
    ("hrl", "madrep/NineRooms3-v0", _rows(TABLE_6_1, TABLE_6_1_MANAGER)),
    ("hrl-transfer", "madrep/NineRooms3-v0", _rows(TABLE_6_1, TABLE_6_1_MANAGER)),
    ("ddqn-per", "madrep/NineRooms3-v0", _rows(TABLE_6_1)),
    ("sil", "madrep/KeyDoorTreasure1-v0", _rows(TABLE_5_1)),
    ("sil", "madrep/NineRooms3-v0", _rows(TABLE_5_1, TABLE_6_2_SIL)),
    ("sil-exp", "madrep/KeyDoorTreasure1-v0", _rows(TABLE_5_1)),
    ("invariant-hrl", "madrep/KeyDoorTreasure1-v0", _rows(TABLE_5_1)),
])
def test_thesis_preset_is_the_tables(agent, env_id, rows):
    want = {k: v for k, v in {**rows, **ALGORITHM}.items() if applies(k, agent)}
    got = thesis_preset(agent, env_id)
    assert got == want
    assert not [k for k in rows if k not in got and applies(k, agent)]
    cfg = preset_config("thesis", env_id, agent=agent)
    for name, value in want.items():
        assert getattr(cfg, name) == value, name
    assert cfg.preset == "thesis"


def test_thesis_preset_departs_from_the_defaults_where_madrep_measured_better():
    assert thesis_preset("hrl")["buffer_size"] == 500_000 and AgentConfig().buffer_size == 50_000
    assert thesis_preset("invariant-hrl")["per_beta"] == 0.4 and AgentConfig().per_beta == 0.1
    assert thesis_preset("hrl")["hidden"] == (32, 32) and AgentConfig().hidden == (64, 64)
    assert preset_config("none", agent="hrl") == AgentConfig(agent="hrl")


def test_preset_on_the_command_line_explicit_options_win_and_config_records_it(tmp_path, capsys):
    from madrep.cli import main

    base = ["train-agent", "--agent", "ddqn-per", "--env", "madrep/NineRooms2-v0", "--steps", "40", "-q"]
    assert main([*base, "--preset", "thesis", "--batch-size", "16", "--out", str(tmp_path / "t")]) == 0
    assert main([*base, "--out", str(tmp_path / "d")]) == 0
    t, d = (json.loads((tmp_path / n / "config.json").read_text())["config"] for n in "td")
    assert (t["preset"], t["batch_size"], t["hidden"], t["buffer_size"], t["input_bins"]) == ("thesis", 16, [32, 32], 500_000, 0)
    assert (d["preset"], d["batch_size"], d["hidden"], d["buffer_size"], d["input_bins"]) == ("none", 100, [64, 64], 50_000, 32)
    line = _err(capsys, [*base, "--preset", "paper", "--out", str(tmp_path / "x")])
    assert line.startswith("madrep: error: --preset: unknown 'paper'")


# ------------------------------------------------------------------ one vocabulary: new spellings, old ones, words
def _config(tmp_path, capsys, *args) -> tuple[dict, list[str]]:
    from madrep.cli import main

    out = tmp_path / "run"
    assert main(["train-agent", "--env", "madrep/NineRooms2-v0", "--steps", "30", "-q", "--overwrite", "--out", str(out), *args]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line]
    return json.loads((out / "config.json").read_text())["config"], err


@pytest.mark.parametrize("agent, old, new, field, value, warning", [
    ("skill-smdp", ["--threshold", "5"], ["--distance-threshold", "5"], "threshold", 5.0, "--threshold is deprecated, use --distance-threshold"),
    ("skill-smdp", ["--threshold-unit", "learned"], ["--distance-threshold-unit", "learned"], "threshold_unit", "learned",
     "--threshold-unit is deprecated, use --distance-threshold-unit"),
    ("skill-smdp", ["--option-batch", "64"], ["--option-batch-size", "64"], "option_batch", 64, "--option-batch is deprecated, use --option-batch-size"),
    ("skill-smdp", ["--mad-batch", "64"], ["--mad-batch-size", "64"], "mad_batch", 64, "--mad-batch is deprecated, use --mad-batch-size"),
    ("skill-smdp", ["--option-bins", "8"], ["--option-input-bins", "8"], "option_bins", 8, "--option-bins is deprecated, use --option-input-bins"),
    ("sil", ["--sil-batch", "64"], ["--sil-batch-size", "64"], "sil_batch", 64, "--sil-batch is deprecated, use --sil-batch-size"),
    ("sil", ["--sil-buffer", "500"], ["--sil-buffer-size", "500"], "sil_buffer", 500, "--sil-buffer is deprecated, use --sil-buffer-size"),
    ("ddqn-per", ["--input-bins", "0"], ["--input-bins", "none"], "input_bins", 0, "--input-bins 0 is deprecated, use --input-bins none"),
    ("skill-smdp", ["--option-bins", "0"], ["--option-input-bins", "none"], "option_bins", 0,
     "--option-bins 0 is deprecated, use --option-input-bins none"),
    ("hrl-transfer", ["--task-steps", "0"], ["--task-steps", "auto"], "task_steps", 0, "--task-steps 0 is deprecated, use --task-steps auto"),
    ("invariant-hrl", ["--inv-ties", "random"], ["--manager-ties", "random"], "manager_ties", "random",
     "--inv-ties is deprecated, use --manager-ties"),
    ("hrl-transfer", ["--tasks", "madrep/NineRooms1-v0"], ["--transfer", "madrep/NineRooms1-v0"], "transfer", "madrep/NineRooms1-v0",
     "--tasks is deprecated, use --transfer"),
    ("hrl", ["--partition", "known", "--partition", ""], ["--partition", "none"], "partition", "",
     "--partition '' is deprecated, use --partition none"),
])
def test_old_spellings_act_as_the_new_ones_with_one_warning(agent, old, new, field, value, warning, tmp_path, capsys):
    extra = ["--partition", "known", "--pretrain-steps", "10", "--transfer", "madrep/NineRooms1-v0"] if agent == "hrl-transfer" else []
    if field == "partition":  # hrl refuses to train without one: the parsed config is what is compared
        from madrep.cli import main

        for args, lines in ((old, [f"madrep: warning: {warning}"]), (new, [])):
            assert main(["train-agent", "--agent", "hrl", *args, "--env", "madrep/NineRooms2-v0", "--out", str(tmp_path / "p")]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert err == [*lines, "madrep: error: --partition: hrl needs a partition run (train-partition / train-compression) or 'known'"]
        return
    got, err = _config(tmp_path, capsys, "--agent", agent, *extra, *old)
    want, err_new = _config(tmp_path, capsys, "--agent", agent, *extra, *new)
    assert got == want and got[field] == value and err_new == []
    assert err == [f"madrep: warning: {warning}"]


def test_sentinel_words_are_the_defaults_shown():
    import typer.main

    from madrep.cli import app

    cmd = typer.main.get_command(app).commands["train-agent"]
    default = {p.name: p.default for p in cmd.params}
    assert (default["partition"], default["transfer"], default["task_steps"], default["input_bins"]) == ("none", "auto", "auto", 32)
    hidden = {o for p in cmd.params if p.hidden for o in p.opts}
    assert hidden == {"--threshold", "--threshold-unit", "--option-batch", "--mad-batch", "--option-bins", "--sil-batch", "--sil-buffer",
                      "--tasks", "--inv-ties"}


def test_an_old_spelling_for_another_agent_is_refused(tmp_path, capsys):
    from madrep.cli import main

    assert main(["train-agent", "--agent", "hrl", "--mad-batch", "5", "--env", "madrep/NineRooms2-v0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "madrep: error: --mad-batch-size does not apply to --agent hrl (it is an option of skill-smdp)"
    assert not (tmp_path / "x").exists()
