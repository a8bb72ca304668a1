"""What the README and docs/ say, against the specs they describe and the files they link."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from airmotor_sim.ros.motor_node import ALL_SPECS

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
    assert listed == {name for name, spec in ALL_SPECS.items() if spec.read_only}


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


#: A Python file the docs name (``airmotor_sim/driver/runtime.py``, ``offline/batch.py``,
#: ``bench/soak.py``, ``test_params.py``), with a test of it after ``::`` (``…``: the
#: test's name begins so).
PYTHON_FILE = re.compile(r'(?<![\w/.$-])((?:[\w-]+/)*\w[\w.]*\.py)\b(?:::(\w+)(…)?)?')
#: A test named after ``::`` without its file, which is then the last one named before it
#: on the line (``test_params.py::test_a``, ``::test_b``).
FURTHER_TEST = re.compile(r'(?<![\w.])::(\w+)(…)?')
#: A dotted name in the package: a module, or a name in a module
#: (``airmotor_sim.recording.bag.recover``).
DOTTED_NAME = re.compile(r'(?<![\w./])airmotor_sim(?:\.\w+)+')
#: Where a file named without a folder is looked for.
SOURCE_FOLDERS = ('airmotor_sim', 'test', 'bench', 'launch')


def python_file(named: str) -> Path | None:
    """The file of this repository the docs mean by ``named``, or None if there is none.

    A path is taken from the repository's root, or from the package's (``driver/plant.py``);
    a test file without its folder from test/; any other file without a folder may be in
    any source folder.
    """
    if '/' in named:
        candidates = [ROOT / named, ROOT / 'airmotor_sim' / named]
    elif named.startswith('test_'):
        candidates = [ROOT / 'test' / named]
    else:
        candidates = [ROOT / named, *(path for folder in SOURCE_FOLDERS
                                      for path in (ROOT / folder).rglob(named))]
    return next((path for path in candidates if path.is_file()), None)


def functions(path: Path) -> set[str]:
    """The names of the functions and methods defined in a Python file."""
    return {node.name for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))}


def top_level_names(path: Path) -> set[str]:
    """The names a Python module defines or imports at its top level."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for target in targets for t in ast.walk(target)
                         if isinstance(t, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((alias.asname or alias.name).split('.')[0] for alias in node.names)
    return names


def module_file(dotted: str) -> Path | None:
    """The file of the package's module ``dotted`` (``airmotor_sim.driver``), or None."""
    path = ROOT.joinpath(*dotted.split('.'))
    for candidate in (path.with_suffix('.py'), path / '__init__.py'):
        if candidate.is_file():
            return candidate
    return None


def missing_dotted_name(dotted: str) -> str | None:
    """Why ``dotted`` names nothing in the package (None if it names a module or a name
    defined in one)."""
    parts = dotted.split('.')
    for length in range(len(parts), 0, -1):
        module = module_file('.'.join(parts[:length]))
        if module is not None:
            break
    if length == len(parts) or parts[length] in top_level_names(module):
        return None
    return f'{dotted}: no {parts[length]} in {module.relative_to(ROOT)}'


def missing_references(document: Path) -> list[str]:
    """Every Python file, test and dotted name of the package that ``document`` names
    and the repository does not have."""
    missing = []
    for line in document.read_text().splitlines():
        named_files = [(m.start(), m.group(1), m.group(2), m.group(3))
                       for m in PYTHON_FILE.finditer(line)]
        tests = [(named, test, prefix) for _, named, test, prefix in named_files if test]
        for m in FURTHER_TEST.finditer(line):
            before = [named for start, named, _, _ in named_files if start < m.start()]
            if before:
                tests.append((before[-1], m.group(1), m.group(2)))
        for _, named, _, _ in named_files:
            if python_file(named) is None:
                missing.append(f'{named}: no such file')
        for named, test, prefix in tests:
            path = python_file(named)
            if path is None:
                continue
            defined = functions(path)
            if not (any(f.startswith(test) for f in defined) if prefix else test in defined):
                missing.append(f'{named}::{test}{prefix or ""}: no such test')
        missing.extend(filter(None, map(missing_dotted_name, DOTTED_NAME.findall(line))))
    return missing


@pytest.mark.parametrize('document', DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_module_test_and_package_name_the_docs_name_exists(document: Path) -> None:
    missing = missing_references(document)
    assert not missing, f'{document.name}: ' + '; '.join(missing)
