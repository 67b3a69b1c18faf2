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
