"""The tables of docs/results.md cannot go stale unseen: each is written by the script that
computed it, between the markers of its name, with the commit and date of its run.

A hand-typed table (a line "| … |" outside every block) fails; so does a block
whose stamp names no script, a script that does not exist or does not write that table, or
a stamp without a commit hash and a date.
"""
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_section import runs_stamp, table_markers, write_table  # noqa: E402

BLOCK = re.compile(r"<!-- table (\S+): written by a script, do not edit -->\n(.*?)\n<!-- end of table \1 -->", re.S)
STAMP = re.compile(r"^\*Written by `(benchmarks/[\w/]+\.py)[^`]*` \((.*)\)\.\*$")


def test_every_table_of_results_is_written_by_a_script():
    text = (ROOT / "docs" / "results.md").read_text()
    blocks = BLOCK.findall(text)
    assert blocks, "no script-written table in docs/results.md"
    opened = re.findall(r"<!-- table (\S+): written by a script", text)
    assert opened == [name for name, _ in blocks], f"empty or unclosed table blocks: {set(opened) - set(dict(blocks))}"
    outside = [line for line in BLOCK.sub("", text).splitlines() if re.match(r"^\|.*\|\s*$", line)]
    assert not outside, f"tables typed by hand in docs/results.md: {outside[:2]}"
    for name, body in blocks:
        lines = body.splitlines()
        assert any(line.startswith("|") for line in lines), f"table {name}: empty (run its script)"
        stamp = STAMP.match(lines[-1])
        assert stamp, f"table {name}: its last line does not say which script wrote it"
        script, runs = ROOT / stamp[1], stamp[2]
        assert script.exists(), f"table {name}: {stamp[1]} does not exist"
        assert f'"{name}"' in script.read_text(), f"table {name}: {stamp[1]} does not write it"
        assert re.search(r"\b[0-9a-f]{7,40}\b", runs) and re.search(r"\b\d{4}-\d{2}-\d{2}\b", runs), \
            f"table {name}: the stamp ({runs}) lacks a commit or a date"


def test_write_table_replaces_only_its_block(tmp_path):
    begin, end = table_markers("t")
    md = tmp_path / "page.md"
    md.write_text(f"# Page\n\nbefore\n{begin}\n| old |\n{end}\nafter\n")
    write_table(md, "t", ["| a | b |", "|---|---|", "| 1 | 2 |"], "benchmarks/x.py", "commit abc1234; 2026-12-24")
    assert md.read_text() == (f"# Page\n\nbefore\n{begin}\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
                              f"*Written by `benchmarks/x.py` (commit abc1234; 2026-12-24).*\n{end}\nafter\n")
    body = BLOCK.search(md.read_text())[2].splitlines()
    assert STAMP.match(body[-1])[1] == "benchmarks/x.py"


def test_write_table_without_its_block_names_the_markers(tmp_path):
    md = tmp_path / "page.md"
    md.write_text("# Page\n")
    with pytest.raises(SystemExit, match="(?s)no block for table 'u'.*<!-- table u"):
        write_table(md, "u", ["| a |"], "benchmarks/x.py", "commit abc1234; 2026-12-24")
    assert md.read_text() == "# Page\n"


def test_runs_stamp_lists_each_commit_and_date_once():
    runs = ((c, d) for c, d in [("b2c3d4e", "2026-12-24"), ("a1b2c3d", "2026-12-17"), ("b2c3d4e", "2026-12-17")])
    assert runs_stamp(runs) == "commits a1b2c3d, b2c3d4e; 2026-12-17, 2026-12-24"
    assert runs_stamp([("a1b2c3d", "2026-12-24")]) == "commit a1b2c3d; 2026-12-24"
