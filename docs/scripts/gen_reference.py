"""Build-time pages for the API reference (mkdocs-gen-files): one page per module of the
``jaxnav`` package (with its subpackages, ``jaxnav.analysis`` among them), rendered from the
docstrings by mkdocstrings, and the section's navigation (``reference/SUMMARY.md``, read by
mkdocs-literate-nav).

The modules are found on disk, so a new module gets its page without an edit here.
"""

from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("jaxnav",)

nav = mkdocs_gen_files.Nav()
with mkdocs_gen_files.open("reference/index.md", "w") as f:
    f.write(
        "# API reference\n\nGenerated from the docstrings of the `jaxnav` package, "
        "one page per module. The engine's layers, in the order of the paper's "
        "Fig. 1, and the equations each implements: [The paper's layers](../paper.md).\n"
    )
nav["Overview"] = "index.md"
for package in PACKAGES:
    for path in sorted((ROOT / package).rglob("*.py")):
        if path.stem == "__main__" or (path.stem.startswith("_") and path.stem != "__init__"):
            continue
        parts = path.relative_to(ROOT).with_suffix("").parts
        module = ".".join(parts[:-1] if path.stem == "__init__" else parts)
        doc = f"{module}.md"
        nav[module] = doc
        with mkdocs_gen_files.open(f"reference/{doc}", "w") as f:
            f.write(f"# `{module}`\n\n::: {module}\n")
with mkdocs_gen_files.open("reference/SUMMARY.md", "w") as f:
    f.writelines(nav.build_literate_nav())
