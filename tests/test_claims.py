"""The numbers of the README and docs/ and the tests that assert them agree (tests/claims.py): each
phrase is in the README or docs/ (README.md and every docs/*.md but the generated docs/CLAIMS.md,
which quotes every phrase and so would make the check unable to fail), each named test exists in a
file that reads the claim, each measurement is within its limit with the headroom stated, and
docs/CLAIMS.md is the table of them all."""
import ast
import re
from pathlib import Path

import pytest

import claims

ROOT = Path(__file__).resolve().parents[1]


def flat(text: str) -> str:
    return re.sub(r"\s+", " ", text)


DOCS = [ROOT / "README.md"] + sorted(p for p in (ROOT / "docs").glob("*.md")
                                    if p.name != "CLAIMS.md")
TEXTS = [flat(p.read_text(encoding="utf-8")) for p in DOCS]  # README.md, then docs/*.md


@pytest.mark.parametrize("key", sorted(claims.CLAIMS))
def test_the_readme_says_it(key):
    """The phrase is in README.md or a docs/*.md (docs/CLAIMS.md excluded)."""
    assert any(flat(claims.CLAIMS[key].readme) in text for text in TEXTS), claims.CLAIMS[key].readme


@pytest.mark.parametrize("key", sorted(claims.CLAIMS))
def test_the_test_exists_and_reads_the_claim(key):
    path, function = claims.CLAIMS[key].test.split("::")
    source = (ROOT / path).read_text(encoding="utf-8")
    names = {n.name for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef)}
    assert function in names, f"{function} is not in {path}"
    claim = claims.CLAIMS[key]
    if claim.source:            # the engine's own tolerance (core/tolerance.py), at the claim's value
        from aov_addon.core.tolerance import TOL
        assert claim.source in source and getattr(TOL, claim.source.split(".")[1]) == claim.limit
        return
    prefixes = [key.rsplit(".", k)[0] for k in range(1, key.count(".") + 1)]
    assert f'"{key}"' in source or any(f'claims.group("{p}")' in source for p in prefixes), \
        f"{path} does not read claims.limit({key!r}) or its group"


@pytest.mark.parametrize("key", sorted(claims.CLAIMS))
def test_the_measurement_is_within_the_limit_with_stated_headroom(key):
    c = claims.CLAIMS[key]
    if c.measured is None:      # the README or docs/ state the asserted bound itself
        assert c.limit > 0
        return
    if c.at_least:
        assert c.measured >= c.limit and (1 - c.limit) <= 5 * (1 - c.measured) or c.note, c
    else:
        assert c.measured <= c.limit, c
        assert c.limit <= 3 * max(c.measured, 1e-4 * c.limit) or c.note, f"{key}: headroom over 3× without a note"


def test_docs_claims_is_the_table():
    assert (ROOT / "docs" / "CLAIMS.md").read_text(encoding="utf-8") == claims.table(), \
        "rerun: .venv/bin/python tests/claims.py > docs/CLAIMS.md"
    assert any("docs/CLAIMS.md" in text for text in TEXTS), \
        "the README or docs/ should point to docs/CLAIMS.md"
