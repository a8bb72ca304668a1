"""docs/architecture.md against the code: its layer table is test_layering's, and it lists
every sub-package and every module of the package, and nothing else.

The page's section "Layers" has a table with a row per part: the layer, the part, what
it holds and what it never imports (parts and third-party packages, in backticks); it
says each import allowed across parts of one layer as "`__main__` imports `cli`". Under
"The parts, module by module" each heading names a sub-package (`` `physics/` ``) or the
package itself (`` `airmotor_sim/` ``), and each list item below it begins with a
module's file name (`` - `model.py`: ``); a sub-package's ``__init__.py`` is not listed.
"""

from __future__ import annotations

import re
from pathlib import Path

from test_layering import FORBIDDEN, FORBIDDEN_THIRD_PARTY, LAYERS, PACKAGE_DIR, SIDEWAYS

ARCHITECTURE = Path(__file__).resolve().parents[1] / 'docs' / 'architecture.md'
#: A row of the layer table: | layer | `part` | holds | never imports |.
LAYER_ROW = re.compile(r'^\| (\d+) \| `(\w+)` \|[^|]*\|([^|]*)\|$', re.MULTILINE)
#: An allowed import across parts of one layer, as the page says it.
SIDEWAYS_IMPORT = re.compile(r'`(\w+)` imports `(\w+)`')
#: A heading of the module lists: the package itself or one sub-package.
PART_HEADING = re.compile(r'^### `(?:airmotor_sim/|(\w+)/)`', re.MULTILINE)
#: A module of a list: its file name first.
MODULE_ITEM = re.compile(r'^- `(\w+\.py)`', re.MULTILINE)


def section(text: str, heading: str) -> str:
    """The text under the level-2 heading ``heading``, up to the next one."""
    start = text.index(f'\n## {heading}\n')
    end = text.find('\n## ', start + 1)
    return text[start:end if end >= 0 else len(text)]


def documented_layers() -> list[tuple[str, int, set[str]]]:
    """Each row of the layer table: the part, its layer and what it never imports."""
    rows = LAYER_ROW.findall(section(ARCHITECTURE.read_text(), 'Layers'))
    return [(part, int(layer), set(re.findall(r'`(\w+)`', never)))
            for layer, part, never in rows]


def documented_modules() -> list[str]:
    """Every module the page lists, as a path in the package (``physics/model.py``), in
    the page's order."""
    text = section(ARCHITECTURE.read_text(), 'The parts, module by module')
    headings = list(PART_HEADING.finditer(text))
    modules = []
    for heading, following in zip(headings, headings[1:] + [None]):
        body = text[heading.end():following.start() if following else len(text)]
        folder = f'{heading.group(1)}/' if heading.group(1) else ''
        modules.extend(folder + name for name in MODULE_ITEM.findall(body))
    return modules


def documented_subpackages() -> set[str]:
    """Every sub-package the page has a list of modules for."""
    text = section(ARCHITECTURE.read_text(), 'The parts, module by module')
    return {m.group(1) for m in PART_HEADING.finditer(text) if m.group(1)}


def test_the_layer_table_is_the_layering_tests() -> None:
    rows = documented_layers()
    assert len(rows) == len({part for part, _, _ in rows}), 'a part has two rows'
    assert {part: layer for part, layer, _ in rows} == LAYERS
    for part, _, never in rows:
        assert never == FORBIDDEN.get(part, set()) | FORBIDDEN_THIRD_PARTY.get(part, set()), part


def test_the_imports_allowed_sideways_are_the_layering_tests() -> None:
    text = section(ARCHITECTURE.read_text(), 'Layers')
    assert set(SIDEWAYS_IMPORT.findall(text)) == SIDEWAYS


def test_every_subpackage_has_its_list_of_modules() -> None:
    subpackages = {path.parent.name for path in PACKAGE_DIR.glob('*/__init__.py')}
    assert documented_subpackages() == subpackages


def test_every_module_is_listed_once_and_no_other() -> None:
    modules = {path.relative_to(PACKAGE_DIR).as_posix() for path in PACKAGE_DIR.rglob('*.py')
               if not (path.name == '__init__.py' and path.parent != PACKAGE_DIR)}
    listed = documented_modules()
    assert sorted(listed) == sorted(set(listed)), 'a module is listed twice'
    assert set(listed) == modules
