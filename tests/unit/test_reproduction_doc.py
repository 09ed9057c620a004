"""docs/reproduction.md's table is what tests/benchmarks/reproduce_section5.py computes."""

from __future__ import annotations

import pytest
import reproduce_section5 as script


def generated_block() -> str:
    document = script.DOC.read_text(encoding="utf-8")
    assert script.BEGIN in document and script.END in document
    return document.split(script.BEGIN, 1)[1].split(script.END, 1)[0]


def test_rows_without_simulation_are_in_the_document_verbatim() -> None:
    """Fast: the campus, the ceilings and Theorem 1's conditions (no simulation needed)."""
    block = generated_block()
    rows = script.compute_rows(simulated=False)
    assert len(rows) >= 10
    table = script.markdown(rows).splitlines()[2:]
    for line in table:
        assert line in block, f"docs/reproduction.md is stale, run --write-doc: {line}"


def test_with_table_replaces_only_between_the_markers() -> None:
    text = f"head\n{script.BEGIN}\nold\n{script.END}\ntail\n"
    assert script.with_table(text, "new") == f"head\n{script.BEGIN}\nnew\n{script.END}\ntail\n"
    with pytest.raises(ValueError):
        script.with_table("no markers", "new")
