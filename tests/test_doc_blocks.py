"""The one reader/writer of the generated docs blocks (benchmarks/doc_blocks.py): a body is
replaced exactly, the rest of the file is kept byte for byte, missing markers are an error."""

from __future__ import annotations

import pytest

from tb3nav.benchmarks import doc_blocks as B

TEXT = ("intro\n<!-- t:begin -->\nold body\n<!-- t:end -->\nmiddle\n"
        "<!-- bench:a:begin -->\n1\n<!-- bench:a:end -->\n<!-- bench:b-2:begin -->\n2\n<!-- bench:b-2:end -->\noutro\n")


def test_replace_block_changes_only_that_body():
    out = B.replace_block(TEXT, "t", "new\nbody\n")
    assert out == TEXT.replace("old body\n", "new\nbody\n")
    assert B.read_block(out, "t") == "new\nbody\n" and B.read_block(TEXT, "t") == "old body\n"
    assert B.replace_block(out, "t", "old body\n") == TEXT
    assert B.read_block(TEXT, "bench:a") == "1\n" and B.read_block(TEXT, "x") is None


def test_missing_markers_are_a_clear_error():
    with pytest.raises(ValueError, match=r"no <!-- x:begin --> \.\.\. <!-- x:end --> block"):
        B.replace_block(TEXT, "x", "y")
    with pytest.raises(ValueError, match="t:end"):  # a begin without its end
        B.replace_block("<!-- t:begin -->\nbody\n", "t", "y")
    with pytest.raises(ValueError, match="stage:begin"):
        B.replace_tail("no tail here\n", "stage", "y")


def test_blocks_of_a_prefix_in_order_and_replace_blocks():
    assert B.blocks(TEXT, "bench:") == [("bench:a", "1\n"), ("bench:b-2", "2\n")]
    assert B.blocks(TEXT) == [("t", "old body\n")]  # no prefix: names [a-z0-9-]+ only
    out = B.replace_blocks(TEXT, lambda bid: f"<{bid}>\n", "bench:")
    assert out == TEXT.replace("\n1\n", "\n<a>\n").replace("\n2\n", "\n<b-2>\n")
    assert B.read_block(out, "t") == "old body\n"


def test_wrap_and_the_open_tail():
    assert B.wrap("t", "x\n") == "<!-- t:begin -->\nx\n<!-- t:end -->\n"
    assert B.read_block("a\n" + B.wrap("t", "x\n") + "b", "t") == "x\n"
    text = "head\n<!-- s:begin -->\nold\ntail\n"
    assert B.read_tail(text, "s") == "old\ntail\n" and B.read_tail("head\n", "s") is None
    assert B.replace_tail(text, "s", "new\n") == "head\n<!-- s:begin -->\nnew\n"
