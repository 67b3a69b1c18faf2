"""docs/equations.md: every `module:name` it lists exists (the index cannot go stale)."""
import importlib
import re
from pathlib import Path

INDEX = Path(__file__).resolve().parents[1] / "docs" / "equations.md"


def test_every_indexed_function_exists():
    refs = re.findall(r"`(madrep(?:\.\w+)+):([\w.]+)`", INDEX.read_text())
    assert len(refs) >= 25
    for module, name in refs:
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)  # AttributeError names the stale entry
        assert callable(obj), (module, name)


def test_every_command_takes_quiet():
    """A script can pass -q to every madrep command: those with long work hide their progress bars, the rest accept it."""
    from madrep.cli import leaf_commands, main

    commands = leaf_commands()
    assert len(commands) >= 20
    missing = [p for p, c in commands.items() if not any("--quiet" in getattr(o, "opts", ()) and "-q" in getattr(o, "opts", ()) for o in c.params)]
    assert missing == []
    assert main(["envs", "-q"]) == 0
