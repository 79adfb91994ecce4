"""The documentation is the repository's own and says what the code does (issue 13 item 13).

docs/model.md states the model completely, with the section numbers the code cites; no doc
sends the reader to a file outside the repository; the numbers docs/model.md gives are the
ones the code computes; the README lists every doc; the Makefile, the README and the docs
make one claim each where they used to make two.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from granchain.assembly import (
    bead_bead_hertz,
    bead_bead_mindlin,
    bead_flat_mindlin,
    bead_guide_hertz,
    bead_guide_mindlin,
    bead_sensor_hertz,
    effective_modulus,
    hertz_contact_time,
    reduced_mass,
    tsuji_coefficient,
)
from granchain.config import build_config
from tests.scenes import make_scene

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
MODEL = ROOT / "docs" / "model.md"
CODE_DIRS = ("granchain", "cli", "tests", "benchmarks", "configs")

# Docs whose owner in issue 13 rewrites their citations of the outside MODEL.md; empty once
# merged.
PENDING_OUTSIDE_CITATIONS: set[str] = set()

# The sections the code cites by number, and the topic each must keep.
SECTION_TOPICS = {
    1: "experiment being simulated",
    2: "discrete elements",
    3: "bead-guide contact",
    4: "finite elements",
    5: "time integration",
    6: "derived quantities",
    7: "what the physics should look like",
    8: "theory to test against",
    9: "leaves out",
}


def model_sections() -> dict[int, str]:
    """Top-level numbered sections of docs/model.md: number -> lower-case title."""
    return {int(m[1]): m[2].lower()
            for m in re.finditer(r"^## (\d+)\. (.+)$", MODEL.read_text(), re.M)}


def sci(value: float) -> str:
    """``value`` as docs/model.md writes it: three significant digits, 9.99e9."""
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def test_no_doc_cites_a_file_outside_the_repository():
    """issue 13 item 13: the README and the docs cite docs/model.md, not ../shared/MODEL.md."""
    offenders = []
    for path in [ROOT / "README.md", *DOCS]:
        if path.name in PENDING_OUTSIDE_CITATIONS:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if "../shared" in line or re.search(r"(?<![\w/])MODEL\.md", line):
                offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert offenders == []


def test_model_md_keeps_the_numbered_sections_with_their_topics():
    """issue 13 item 13: sections 1-9 keep the numbers and topics the code comments cite."""
    sections = model_sections()
    for number, topic in SECTION_TOPICS.items():
        assert topic in sections.get(number, ""), (number, sections.get(number))
    assert sorted(sections) == list(range(1, max(sections) + 1))  # no gap, no duplicate


def test_every_section_the_code_cites_exists():
    """issue 13 item 13: each "MODEL.md section N" / "model.md §N" in the code (which the
    lead rewrites to docs/model.md) names a section docs/model.md has."""
    cite = re.compile(r"model\.md,?\s+(?:sections?|§)\s*(\d+)(?:\s*(?:-|and)\s*(\d+))?",
                      re.I)
    sections = model_sections()
    cited = {}
    for top in CODE_DIRS:
        for path in (ROOT / top).rglob("*"):
            if path.suffix not in (".py", ".yaml") or path == Path(__file__):
                continue
            for m in cite.finditer(path.read_text()):
                last = int(m[2] or m[1])
                for number in range(int(m[1]), last + 1):
                    cited.setdefault(number, path.relative_to(ROOT))
    assert cited, "the code cites no section: the pattern is wrong"
    assert {n: p for n, p in cited.items() if n not in sections} == {}


def test_model_md_states_the_coefficients_the_code_computes():
    """issue 13 item 13: the Hertz, Tsuji and Mindlin coefficients, the restitution-free
    contact times and v0 that docs/model.md gives are the code's, for the paper's scene."""
    scene = make_scene(mass=14.1e-3)
    heavy = make_scene(mass=678e-3)
    text = MODEL.read_text()
    m = scene.beads.mass
    a_bb, a_w, b = bead_bead_hertz(scene), bead_sensor_hertz(scene), bead_guide_hertz(scene)
    alpha = scene.contact.alpha_n
    e_ss = effective_modulus(scene.beads.material, scene.beads.material)
    e_sg = effective_modulus(scene.beads.material, scene.guides.material)
    rows = {
        "bead / bead": [f"{e_ss / 1e9:.1f} GPa", sci(a_bb),
                        f"| {tsuji_coefficient(alpha, m / 2, a_bb):.0f} |"],
        "bead / sensor (A_w)": [f"{e_ss / 1e9:.1f} GPa", sci(a_w),
                                f"| {tsuji_coefficient(alpha, m, a_w):.0f} |"],
        "bead / guide (B, section 3)": [f"{e_sg / 1e9:.3f} GPa", sci(b),
                                        f"| {tsuji_coefficient(alpha, m, b):.1f} |"],
    }
    for label, values in rows.items():
        row = next(line for line in text.splitlines() if line.startswith(f"| {label} |"))
        for value in values:
            assert value in row, (label, value, row)
    kt = [bead_bead_mindlin(scene), bead_flat_mindlin(scene, scene.sensor),
          bead_guide_mindlin(scene)]
    stated = re.search(r"`bead_bead_mindlin`\s+\(k_t = (\S+) N/m\^1\.5\), `bead_flat_mindlin`"
                       r"\s+\((\S+)\), `bead_guide_mindlin`\s+\(section 3:\s+([^)]+)\)", text)
    assert stated.groups() == tuple(sci(k) for k in kt)
    assert f"v0 = sqrt(2 g h) = {scene.striker.impact_velocity:.3f} m/s" in text
    times = [hertz_contact_time(reduced_mass(s.striker.mass, m), s.beads.radius, e_ss,
                                s.striker.impact_velocity) for s in (scene, heavy)]
    assert f"{times[0] * 1e6:.0f} µs (14.1 g) to {times[1] * 1e6:.0f} µs (678 g)" in text
    assert "α_n = 0.01 gives e = 0.986" in text  # tests/core/test_chain1d.py measures it


def test_readme_lists_every_doc_and_keeps_the_two_command_quick_start():
    """issue 13 item 13: every docs/*.md is in the README, troubleshooting among them."""
    readme = (ROOT / "README.md").read_text()
    docs_list = readme.split("## Documentation", 1)[1].split("\n## ", 1)[0]
    assert [p.name for p in DOCS if f"docs/{p.name}" not in docs_list] == []
    for name in ("troubleshooting", "model", "config", "cli", "validity", "reliability"):
        assert f"docs/{name}.md" in docs_list
    assert re.search(r"^make demo\s", readme, re.M) and re.search(r"^make test\s", readme, re.M)


def test_the_makefile_gives_bench_deflection_one_duration():
    """issue 13 item 13: the comment above bench-deflection states one duration (it gave
    20 and 35 min), the one docs/accuracy.md gives for the same four calls."""
    makefile = (ROOT / "Makefile").read_text()
    comment = re.search(r"((?:^#.*\n)+)bench-deflection:", makefile, re.M)[1]
    durations = re.findall(r"about (\d+) min", comment)
    assert len(durations) == 1
    accuracy = (ROOT / "docs" / "accuracy.md").read_text()
    assert f"about {durations[0]} min on 2 cores" in accuracy


def test_no_doc_says_a_step_budget_failure_comes_when_the_run_starts():
    """issue 13 item 13: solver.max_steps is checked at config load, from an estimate
    made before anything is built, not as a failed run "before it starts"."""
    for path in [ROOT / "README.md", *DOCS]:
        assert "before it starts" not in path.read_text(), path.name


def test_troubleshooting_covers_what_a_new_user_meets_and_its_yaml_loads():
    """issue 13 item 13: decimal commas and unit strings, bare SI numbers, output rates,
    interrupted sweeps and the model's validity, each with a command; its YAML example
    gives the masses it says."""
    text = (ROOT / "docs" / "troubleshooting.md").read_text()
    for needle in ('"14,1 g"', '"14.1 g"', "Bare numbers are SI", "14.1 kg",
                   "solver.sample_rate", "20 samples", "run **the same command** again",
                   "resume with: granchain sweep", "solver.max_overlap_ratio",
                   "docs/validity.md"):
        assert needle in text, needle
    block = re.search(r"```yaml\n(.*?)```", text, re.S)[1]
    masses = [s.striker.mass for s in build_config(yaml.safe_load(block)).scenes]
    assert masses == pytest.approx([14.1e-3, 21.2e-3, 28.2e-3], rel=1e-12)
