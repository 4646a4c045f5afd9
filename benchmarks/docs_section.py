"""Write a benchmark's output into a markdown file under docs/ (shared by the benchmark scripts):
a whole "## " section, or one table between its markers with the commit and date of its run."""
from __future__ import annotations

import fcntl
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the folders whose code decides a result: a checkout with changes there is not its commit
CODE = ("fem_shells", "benchmarks", "demos", "scenes")


def head_commit() -> str:
    """The short hash of the checkout's HEAD (the tables say which code wrote them), with
    "+changes" when fem_shells/, benchmarks/, demos/ or scenes/ differ from it."""
    git = ["git", "-C", str(ROOT)]
    commit = subprocess.run(git + ["rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    changed = subprocess.run(git + ["status", "--porcelain", "--untracked-files=no", "--", *CODE],
                             capture_output=True, text=True).stdout.strip()
    return commit + ("+changes" if changed else "")


def write_section(md: Path, lines: list[str]) -> None:
    """Put the section ``lines`` (its first line its "## " heading) into ``md``: in place of the
    section of that heading (up to the next "## " heading) when there is one, else at the end."""
    section = "\n".join(lines).rstrip("\n") + "\n"
    text = md.read_text() if md.exists() else "# Benchmarks\n"
    pattern = re.escape(lines[0]) + r".*?(?=\n## |\Z)"
    if re.search(pattern, text, flags=re.S):
        text = re.sub(pattern, lambda _: section, text, count=1, flags=re.S)
    else:
        text = text.rstrip() + "\n\n" + section
    md.write_text(text.rstrip() + "\n")


def runs_stamp(runs) -> str:
    """What a table's rows ran at, from their (commit, date) pairs: "commit c1; d1" or
    "commits c1, c2; d1, d2" (each listed once, sorted)."""
    runs = list(runs)
    commits, dates = sorted({c for c, _ in runs}), sorted({d for _, d in runs})
    return f"commit{'s' if len(commits) > 1 else ''} {', '.join(commits)}; {', '.join(dates)}"


def table_markers(name: str) -> tuple[str, str]:
    """The comment lines that open and close table ``name`` in a markdown file."""
    return f"<!-- table {name}: written by a script, do not edit -->", f"<!-- end of table {name} -->"


def write_table(md: Path, name: str, lines: list[str], script: str, runs: str) -> None:
    """Put the table ``lines`` (a markdown table, with its notes) between the markers of table
    ``name`` in ``md`` (:func:`table_markers`), followed by the line "*Written by `script`
    (runs).*", where ``runs`` says at which commit(s) and on which date(s) its rows were
    computed. Only the block changes; a file without the markers is an error (place them
    where the table belongs, then rerun), so that a table never lands where no one reads it.
    The file is locked while it is rewritten: scripts on the two cores may write their tables
    into the same file."""
    begin, end = table_markers(name)
    with open(md, "r+", encoding="utf-8") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        text = f.read()
        if begin not in text or end not in text:
            raise SystemExit(f"{md}: no block for table {name!r}; put the two lines\n{begin}\n{end}\n"
                             "where the table belongs and rerun")
        head, rest = text.split(begin, 1)
        f.seek(0)
        f.write(head + "\n".join([begin, *lines, "", f"*Written by `{script}` ({runs}).*", end]) + rest.split(end, 1)[1])
        f.truncate()
