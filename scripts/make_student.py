"""The student edition of the notebooks: each solution removed, outputs cleared.

    python scripts/make_student.py            # notebooks/*.ipynb -> build/student/*.ipynb  (make student)

A solution is the lines between nbgrader's markers ``### BEGIN SOLUTION`` and ``### END SOLUTION`` in a
code cell; they are replaced, at the markers' indentation, by nbgrader's own default stub::

    # YOUR CODE HERE
    raise NotImplementedError()

so an instructor who uses nbgrader can take notebooks/ as its source as they are (its
``generate_assignment`` makes the same student cells); this small script is ours, to avoid nbgrader's
database and course layout for a workbook without grading. Every checker reports the stub as "not written
yet" (cgm_lite/exercises/answers.py). The committed notebooks stay the instructor edition.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
STUB = ["# YOUR CODE HERE", "raise NotImplementedError()"]


def strip_solutions(source: str, where: str = "cell") -> tuple[str, int]:
    """``source`` with every marked solution replaced by the stub; returns (text, solutions removed)."""
    out, inside, removed = [], None, 0
    for line in source.split("\n"):
        mark = line.strip()
        if mark == BEGIN:
            if inside is not None:
                raise ValueError(f"{where}: {BEGIN} inside another solution")
            inside = line[:len(line) - len(line.lstrip())]
            out += [inside + s for s in STUB]
        elif mark == END:
            if inside is None:
                raise ValueError(f"{where}: {END} without {BEGIN}")
            inside, removed = None, removed + 1
        elif inside is None:
            out.append(line)
    if inside is not None:
        raise ValueError(f"{where}: {BEGIN} without {END}")
    return "\n".join(out), removed


def student_notebook(nb: dict, name: str = "notebook") -> tuple[dict, int]:
    nb = json.loads(json.dumps(nb))
    total = 0
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            text, n = strip_solutions("".join(cell["source"]), f"{name} cell {i}")
            lines = text.split("\n")
            cell["source"] = [ln + "\n" for ln in lines[:-1]] + [lines[-1]]
            cell["outputs"], cell["execution_count"] = [], None
            total += n
    return nb, total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=ROOT / "notebooks")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "student")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for path in sorted(args.src.glob("[0-9]*.ipynb")):
        nb, n = student_notebook(json.loads(path.read_text()), path.name)
        tmp = args.out / (path.name + ".tmp")
        tmp.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")
        tmp.replace(args.out / path.name)
        print(f"{path.name}: {n} solution(s) removed -> {args.out / path.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
