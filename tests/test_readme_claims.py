"""The README's claims of issue 22: what granchain reproduces (item 7: the paper's model, not
its measurements, with where they part in docs/validation.md) and how to share and archive a
store (item 8: store pack)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_the_readme_says_it_reproduces_the_papers_model_not_its_measurements():
    """issue 22 item 7: the README's opening no longer says granchain reproduces the paper
    outright: it implements and reproduces the paper's model, says it does not reproduce
    the measurements (with docs/validation.md's numbers) and points to the sections of
    docs/validation.md where the model and the measurements part, which exist."""
    opening = _flat(README.split("## Two commands")[0])
    assert "granchain reproduces Yang" not in opening
    assert "implements the model of Yang, Dunatunga & Daraio" in opening
    assert "reproduces that model over the paper's test matrix" in opening
    assert "It does not reproduce the paper's *measurements*" in opening
    validation = (ROOT / "docs/validation.md").read_text()
    for section in ("a. The paper's model against the data",
                    "e. The must-show check, and what is left"):
        assert f"*{section}*" in opening and f"### {section}" in validation
    assert "docs/validation.md says where the model and the measurements part" in opening
    flat = _flat(validation)
    for claim, source in (("by 13-27 %", "by 13-27 %"), ("4-8.5 ×", "4x (678 g) and 8.5x"),
                          ("(−14 %, +17 %)", "| −14.1 % | +17.3 % |")):
        assert claim in opening and source in flat
    results = _flat((ROOT / "docs/results.md").read_text())
    assert "0.78 for a 14.1 g striker to 0.30 for 678 g" in opening
    assert "0.78 → 0.30 (40.5 mm)" in results


def test_the_readme_says_how_to_share_and_archive_a_store():
    """issue 22 item 8: the README says the index alone holds no run and gives the command
    that packs a store into one file, and what a sweep into the pack does."""
    section = _flat(README.split("### Sharing and archiving a store")[1].split("\n## ")[0])
    assert "mailed or archived alone, `results/paper.h5` holds no run" in section
    assert re.search(r"granchain store pack results/paper\.h5 \S+\.h5", section)
    assert "A sweep into it (`-o paper-results.h5`) resumes it" in section
