"""The documentation says what the code does: the README's topic table is the contract's, every
docs/ page and section the code cites exists, and no file cites material outside the repo."""
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SUFFIXES = ('.py', '.yaml', '.sh', '.xml', '.json', '.md')
SOURCES = [p for d in ('src', 'scripts', 'test') for p in (REPO / d).rglob('*')
           if p.suffix in SUFFIXES and '.venv' not in p.parts]


def test_readme_topic_table_is_the_contract():
    from hsv_msgs_py.topics import topic_table_markdown
    readme = (REPO / 'README.md').read_text()
    assert f'<!-- topic-table:start -->\n{topic_table_markdown()}\n<!-- topic-table:end -->' \
        in readme


def test_every_cited_doc_and_section_exists():
    cited = re.compile(r'docs/([a-z_-]+\.md)(?:,? \(?"([^"]+)")?')
    missing = []
    for path in SOURCES + [REPO / 'README.md', *(REPO / 'docs').glob('*.md')]:
        for m in cited.finditer(path.read_text(errors='replace')):
            doc = REPO / 'docs' / m.group(1)
            if not doc.exists():
                missing.append(f'{path.relative_to(REPO)}: docs/{m.group(1)}')
            elif m.group(2):
                headings = {h.strip('# ').strip() for h in doc.read_text().splitlines()
                            if h.startswith('#')}
                if not any(h.startswith(m.group(2)) for h in headings):
                    missing.append(f'{path.relative_to(REPO)}: docs/{m.group(1)} "{m.group(2)}"')
    assert not missing, missing


def test_nothing_cites_material_outside_the_repository():
    outside = [str(p.relative_to(REPO)) for p in SOURCES + [REPO / 'README.md']
               if p.name != 'test_docs.py'
               and re.search(r'shared/reference|hsv-model\.md|control-notes|ros2-notes',
                            p.read_text(errors='replace'))]
    assert not outside, outside
