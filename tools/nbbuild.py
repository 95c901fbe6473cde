"""Tiny helper for authors: build a notebook from a list of ("md"|"code", source) cells.

    from tools.nbbuild import write_notebook
    write_notebook("notebooks/00_welcome.ipynb", [("md", "# Title"), ("code", "print(1)")])

Then execute it in place (`make notebooks`) so the committed file carries the outputs CI compares.
"""
from __future__ import annotations

import nbformat


def write_notebook(path: str, cells: list[tuple[str, str]]) -> None:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for kind, src in cells:
        src = src.strip("\n")
        nb.cells.append(nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src))
    nbformat.write(nb, path)
