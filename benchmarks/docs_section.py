"""Write a benchmark's section into a markdown file under docs/ (shared by the benchmark scripts)."""
from __future__ import annotations

import re
from pathlib import Path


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
