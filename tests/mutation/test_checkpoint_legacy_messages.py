"""A release-0.3 ``state.json``'s refusals name the file (issue 36's mutation run: the path was not
asserted)."""

from __future__ import annotations

import hashlib
import json
import re

import pytest

from train.checkpoint import CheckpointError, read_state


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"iteration": -1}, "'iteration' must be a whole number, got -1"),
        ({"files": {"model.zip": 1}}, "'files' must be an object of SHA-256 hashes"),
    ],
)
def test_a_release_0_3_state_s_refusal_names_state_json(tmp_path, changes, message):
    ck = tmp_path / "checkpoint"
    ck.mkdir()
    (ck / "model.zip").write_bytes(b"zip")
    state = {"iteration": 1, "timesteps": 0, "phase": 0, "files": {"model.zip": hashlib.sha256(b"zip").hexdigest()}}
    (ck / "state.json").write_text(json.dumps({**state, **changes}))
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(ck / 'state.json'))}: {re.escape(message)}$"):
        read_state(tmp_path, allow_pickle=True)
