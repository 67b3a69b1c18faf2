"""Option parsing shared by the command modules."""
from __future__ import annotations

import json
from typing import Optional

from madrep.errors import BadInput


def json_object(text: Optional[str], option: str) -> dict:
    """Parse a JSON-object option such as ``--env-kwargs``; BadInput naming the option otherwise."""
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise BadInput(f"{option}: not valid JSON ({e.msg} at character {e.pos})") from None
    if not isinstance(value, dict):
        raise BadInput(f"{option}: expected a JSON object like '{{\"random_start\": true}}', got {text!r}")
    return value
