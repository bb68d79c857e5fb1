"""Write the ablation table into docs/results.md (between the RESULTS markers) and copy each
finished run's progress.csv and val report (summary and episode rows) into results/ablation/.

Usage: python experiments/finalize_results.py OUT_DIR [OUT_DIR ...]
(one table over every directory's runs: e.g. the screening runs and the paper-budget ones)
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from summarise import markdown, summarise

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- RESULTS BEGIN -->", "<!-- RESULTS END -->"


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__.strip())
    outs = [Path(a) for a in sys.argv[1:]]
    table, source = [], {}
    for out in outs:
        for e in summarise(out):
            if "val" not in e:  # finished and evaluated runs only
                continue
            if e["run"] in source:
                sys.exit(f"finalize_results: run {e['run']} is in both {source[e['run']]} and {out}")
            source[e["run"]] = out
            table.append(e)
    table.sort(key=lambda e: e["run"])
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    block = f"{BEGIN}\n{markdown(table)}{END}"
    if "RESULTS_TABLE" in text:
        text = text.replace("RESULTS_TABLE", block)
    else:
        text = text[: text.index(BEGIN)] + block + text[text.index(END) + len(END) :]
    doc.write_text(text)
    dest = ROOT / "results" / "ablation"
    dest.mkdir(parents=True, exist_ok=True)
    for e in table:
        out = source[e["run"]]
        shutil.copyfile(out / e["run"] / "progress.csv", dest / f"{e['run']}-progress.csv")
        shutil.copyfile(out / f"{e['run']}-val.json", dest / f"{e['run']}-val.json")
        rows = f"{e['run']}-val.episodes.jsonl"  # the report's per-episode rows (train/report_io.py)
        if (out / rows).exists():
            shutil.copyfile(out / rows, dest / rows)
        shutil.copyfile(out / e["run"] / "config.json", dest / f"{e['run']}-config.json")
    (dest / "summary.json").write_text(json.dumps(table, indent=1) + "\n")
    print(f"{len(table)} runs -> {doc} and {dest}")


if __name__ == "__main__":
    main()
