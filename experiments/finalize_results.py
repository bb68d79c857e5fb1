"""Write the ablation table into docs/results.md (between the RESULTS markers) and copy each
finished run's progress.csv and val report (summary and episode rows) into results/ablation/.

Usage: python experiments/finalize_results.py OUT_DIR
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
    out = Path(sys.argv[1])
    table = [e for e in summarise(out) if "val" in e]  # finished and evaluated runs only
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
