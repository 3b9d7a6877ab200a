"""The dataset card: a ``README.md`` in the dataset directory that explains the folder to
someone who has only the folder, in the Hugging Face layout.

The YAML header declares one config per non-empty table, each pointing at the Parquet
file the manifest names, so ``datasets.load_dataset(DIR, "steps")`` loads the table.
Below it: licence, citation, row counts and how to read the tables with pandas, duckdb
or ``datasets``. The store rewrites the card after every commit (table file names change
with their content). Text a person writes below the END_MARK line is kept.

This module builds text from a manifest; :mod:`choreo.dataset.store` writes it.
"""

from __future__ import annotations

import json

from choreo.dataset.records import TABLES

CARD_NAME = "README.md"
END_MARK = "<!-- end of the generated card: text below this line is kept when the card is regenerated -->"

CHOREONET_BIBTEX = """@inproceedings{ye2020choreonet,
  title     = {ChoreoNet: Towards Music to Dance Synthesis with Choreographic Action Unit},
  author    = {Ye, Zijie and Wu, Haozhe and Jia, Jia and Bu, Yaohua and Chen, Wei and Meng, Fanbo and Wang, Yanfeng},
  booktitle = {Proceedings of the 28th ACM International Conference on Multimedia},
  pages     = {744--752},
  year      = {2020},
  doi       = {10.1145/3394171.3414005}
}"""

DEFAULT_LICENSE = "unknown"  # the Hugging Face value for "not stated": the owner sets it with 'choreo card --license'


def _yaml_str(text: str) -> str:
    # A JSON string is a valid YAML double-quoted scalar: no YAML library needed, no quoting pitfalls.
    return json.dumps(text, ensure_ascii=False)


def _first_line(doc: str | None) -> str:
    return " ".join((doc or "").strip().split())


def build_card(manifest, existing: str | None = None) -> str:
    """The card text for ``manifest`` (a :class:`choreo.dataset.store.Manifest`).

    ``existing`` is the README.md already in the folder: what follows its END_MARK is
    kept; a README without the mark (written by a person) is kept whole below the card.
    """
    license_id = manifest.license or DEFAULT_LICENSE
    tables = {name: e for name, e in manifest.tables.items() if e.rows > 0}
    lines = [
        "---",
        f"license: {_yaml_str(license_id)}",
        f"pretty_name: {_yaml_str(manifest.title or 'CAU dataset')}",
        "tags:",
        "- dance",
        "- music",
        "- motion-capture",
        "- choreography",
    ]
    if tables:
        lines.append("configs:")
        for name, e in sorted(tables.items(), key=lambda kv: list(TABLES).index(kv[0])):
            lines += [f"- config_name: {name}", "  data_files:", "  - split: train", f"    path: {_yaml_str(e.path)}"]
    lines += ["---", ""]

    title = manifest.title or "CAU dataset"
    lines += [
        f"# {title}",
        "",
        "A dataset of choreographic action units (CAUs) in the format of choreo-toolkit: music tracks and their",
        "beat grids, the CAU library with its motion-capture clips, and choreographies (CAU sequences on the beat)",
        "with their revision history. Each table is one Parquet file; `dataset.json` names the current file of",
        f"each table (its name changes with its content). This card was written for revision {manifest.revision}",
        f"(`{manifest.message}`); the store rewrites it on every commit.",
        "",
        "## Tables",
        "",
        "| table | rows | one row is | file |",
        "|---|---:|---|---|",
    ]
    for name, e in manifest.tables.items():
        lines.append(f"| `{name}` | {e.rows} | {_first_line(TABLES[name].__doc__)} | `{e.path}` |")
    lines += [
        "",
        "Column types, units and constraints: the JSON Schemas of choreo-toolkit (`schemas/<table>.schema.json`),",
        "and each Parquet column's `description` field.",
        "",
    ]
    if manifest.dance_types:
        lines += [
            "## Dance types declared by this dataset",
            "",
            "| code | name | beats per bar | tempo [bpm] |",
            "|---|---|---:|---|",
        ]
        for d in manifest.dance_types:
            lines.append(f"| `{d.code}` | {d.name} | {d.beats_per_bar} | {d.min_bpm:g} to {d.max_bpm:g} |")
        lines.append("")
    example = tables.get("steps") or next(iter(tables.values()), None)
    ex_name = "steps" if "steps" in tables else next(iter(tables), "steps")
    ex_path = example.path if example else f"tables/{ex_name}.<hash>.parquet"
    lines += [
        "## Load it",
        "",
        "```python",
        "import json, pandas as pd",
        'manifest = json.load(open("dataset.json"))',
        f'{ex_name} = pd.read_parquet(manifest["tables"]["{ex_name}"]["path"])',
        "",
        "import duckdb",
        f"duckdb.sql(\"SELECT count(*) FROM '{ex_path}'\")",
        "",
        "import datasets",
        f'datasets.load_dataset(".", "{ex_name}")  # one config per non-empty table, split \'train\'',
        "",
        "from choreo.dataset.store import Dataset  # choreo-toolkit: typed tables, safe writes",
        f'Dataset(".").read("{ex_name}")',
        "```",
        "",
        "Check it with `choreo validate .` (exit 0: no errors).",
        "",
        "## Licence",
        "",
        (
            f"`{license_id}`."
            if manifest.license
            else "Not stated yet (`unknown`). The owner sets it with `choreo card DIR --license SPDX-ID`."
        ),
        "",
        "## Citation",
        "",
        "The CAU formulation and the release this format reads come from ChoreoNet; cite it when you use CAUs:",
        "",
        "```bibtex",
        CHOREONET_BIBTEX,
        "```",
        "",
        END_MARK,
        "",
    ]
    card = "\n".join(lines)
    if existing:
        kept = existing.split(END_MARK, 1)[1].lstrip("\n") if END_MARK in existing else existing
        if kept.strip():
            card += "\n" + kept
    return card
