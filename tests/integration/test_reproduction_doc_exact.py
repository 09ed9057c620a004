"""docs/reproduction.md is exactly what reproduce_section5.py computes, simulations included
(about 6 s of CPU: the slow tier; tests/unit/test_reproduction_doc.py checks the rest fast)."""

from __future__ import annotations

import pytest
import reproduce_section5 as script

pytestmark = pytest.mark.integration


def test_the_document_is_the_scripts_table_exactly() -> None:
    """All rows, simulations included (about 6 s of CPU)."""
    document = script.DOC.read_text(encoding="utf-8")
    expected = script.with_table(document, script.markdown(script.compute_rows()))
    assert expected == document, "docs/reproduction.md is stale: run reproduce_section5.py " \
        "--write-doc"
