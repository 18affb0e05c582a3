"""Write angle-bracket averages such as <x_min> as ⟨x_min⟩ in prose and tables of Markdown files.

Browsers (and GitHub) read ``<x_min>`` outside a code span as an HTML tag and drop it; inside backticks
and fenced code it is literal text and is left alone. Usage: ``python tools/fix_doc_symbols.py FILE...``
(``--check``: list what would change and exit 1 if anything would)."""
from __future__ import annotations

import re
import sys
from pathlib import Path

# an average or a placeholder, not an HTML tag: <x_min>, <S>, <S²>, <x>, P(<x_min>)
SYMBOL = re.compile(r"<(x_min|x|S|S²|S\^2|σ|Σ|ε|s|n|m|n_sites|steps|Σdσ)>")
FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")


def fix_line(line: str) -> str:
    out, pos = [], 0
    for m in CODE_SPAN.finditer(line):
        out.append(SYMBOL.sub(r"⟨\1⟩", line[pos:m.start()]))
        out.append(m.group(0))
        pos = m.end()
    out.append(SYMBOL.sub(r"⟨\1⟩", line[pos:]))
    return "".join(out)


def fix_text(text: str) -> str:
    lines, fenced = [], False
    for line in text.split("\n"):
        if FENCE.match(line):
            fenced = not fenced
            lines.append(line)
        else:
            lines.append(line if fenced else fix_line(line))
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    check = "--check" in argv
    changed = []
    for name in (a for a in argv if a != "--check"):
        p = Path(name)
        text = p.read_text(encoding="utf-8")
        new = fix_text(text)
        if new != text:
            changed.append(name)
            if not check:
                p.write_text(new, encoding="utf-8")
    for name in changed:
        print(("would fix " if check else "fixed ") + name)
    return 1 if (check and changed) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
