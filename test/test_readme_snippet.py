"""The README's "Using the pieces" example runs as written (it is sized to take seconds): a change
that breaks it fails here, not in a user's first session."""
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## Using the pieces"


def _snippet() -> str:
    text = README.read_text()
    assert SECTION in text, f"README.md has no {SECTION!r} section"
    body = text.split(SECTION, 1)[1]
    body = re.split(r"\n#{2,3} ", body, maxsplit=1)[0]  # up to the next (sub)section
    blocks = re.findall(r"```python\n(.*?)```", body, flags=re.S)
    assert blocks, f"the {SECTION!r} section has no python code block"
    return blocks[0]


def test_using_the_pieces_snippet_runs(tmp_path, monkeypatch):
    code = _snippet()
    assert "trainer.step(batch)" in code, "the example should drive the trainer's own iteration"
    monkeypatch.chdir(tmp_path)  # its run_dir is relative
    ns: dict = {"__name__": "readme_snippet"}
    exec(compile(code, f"{README}:{SECTION}", "exec"), ns)
    trainer, actor, metrics = ns["trainer"], ns["actor"], ns["metrics"]
    assert trainer.iteration == 4 and trainer.frames == 1024
    # step updated the normaliser (what a hand-written loop forgets)
    assert float(actor.observation_normalizer.count) == pytest.approx(1024, abs=1e-3)
    assert "train/loss_objective" in metrics and "disc/loss_discriminator" in metrics
