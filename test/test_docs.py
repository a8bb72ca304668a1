"""What the README and docs/ say, against the specs they describe and the files they link."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from airmotor_sim.driver.motor_parameters import MotorNodeParameters

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
DOCS = sorted([README, *(ROOT / 'docs').glob('*.md')])

#: A Markdown link or image: [text](target) or ![alt](target); the target up to a space
#: (a title) or the closing parenthesis.
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)')
#: Fenced code blocks, whose brackets are code, not links.
FENCE = re.compile(r'^```.*?^```', re.MULTILINE | re.DOTALL)


def test_the_readme_lists_exactly_the_read_only_parameters_of_motor_node() -> None:
    text = README.read_text()
    section = text[text.index('## motor_node'):text.index('## speed_controller')]
    paragraph = section[section.index('Read-only'):section.index('Everything else')]
    listed = set(re.findall(r'`(\w+)`', paragraph))
    assert listed == {name for name, spec in MotorNodeParameters.SPECS.items() if spec.read_only}


def anchors(path: Path) -> set[str]:
    """The anchors GitHub gives the headings of a Markdown file."""
    headings = re.findall(r'^#+ (.+)$', FENCE.sub('', path.read_text()), re.MULTILINE)
    slugs = set()
    for heading in headings:
        slug = re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')
        slugs.add(slug)
    return slugs


def relative_links(path: Path) -> list[str]:
    """Every link of a Markdown file to a file of this repository (not a URL)."""
    targets = LINK.findall(FENCE.sub('', path.read_text()))
    return [t for t in targets if not re.match(r'[a-z][a-z0-9+.-]*:', t)]


@pytest.mark.parametrize('document', DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_points_to_an_existing_file_and_heading(document: Path) -> None:
    broken = []
    for target in relative_links(document):
        file_part, _, anchor = target.partition('#')
        linked = (document.parent / file_part).resolve() if file_part else document
        if not linked.exists():
            broken.append(f'{target}: no such file')
        elif anchor and linked.suffix == '.md' and anchor not in anchors(linked):
            broken.append(f'{target}: no heading #{anchor} in {linked.name}')
    assert not broken, f'{document.name}: ' + '; '.join(broken)
