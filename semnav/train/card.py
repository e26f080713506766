"""The metric tables of docs/MODEL_CARD.md, printed from the shipped checkpoints' JSON files.

    .venv/bin/python -m semnav.train.card [ASSETS_DIR] [--baseline runs/navae/arcs_eval_unseen.json]

Reads <ASSETS_DIR>/<variant>/meta.json (training time, best validation record) and
<ASSETS_DIR>/<variant>/eval_unseen.json (`semnav evaluate generator` on the held-out `unseen` set),
for the variants campus, basel and nocol, and prints two Markdown tables. Missing variants are
listed as missing, not invented.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

VARIANTS = ("campus", "basel", "nocol")
ASSETS = Path(__file__).resolve().parent.parent / "assets" / "navae"

VAL_COLS = (
    ("best epoch", "best_epoch", "{:d}"),
    ("time to best [min]", "train_seconds", "{:.1f}"),
    ("val minADE [m]", "val_minade", "{:.2f}"),
    ("val minFDE [m]", "val_minfde", "{:.2f}"),
    ("val coverage", "val_coverage", "{:.3f}"),
    ("val NTR %", "val_ntr", "{:.1f}"),
    ("val NTR strict %", "val_ntr_strict", "{:.2f}"),
)
UNSEEN_COLS = (
    ("minADE [m]", "min_ade_m", "{:.2f}"),
    ("minFDE [m]", "min_fde_m", "{:.2f}"),
    ("coverage (1 m)", "coverage", "{:.3f}"),
    ("NTR %", "ntr_pct", "{:.1f}"),
    ("NTR strict %", "ntr_strict_pct", "{:.2f}"),
    ("NTR feasible %", "ntr_feasible_pct", "{:.1f}"),
    ("diversity [m]", "diversity_m", "{:.2f}"),
    ("feasible", "feasible_frac", "{:.3f}"),
    ("accel ok", "accel_ok_frac", "{:.3f}"),
    ("I_seg ok", "seg_ok_frac", "{:.3f}"),
)


def _fmt(fmt: str, v: Any) -> str:
    if v is None:
        return "-"
    return fmt.format(int(v) if fmt == "{:d}" else float(v))


def _val_row(meta: dict[str, Any]) -> dict[str, Any]:
    rec = dict(meta.get("best_record", {}))
    rec["best_epoch"] = meta.get("best_epoch")
    ts = meta.get("train_seconds")
    rec["train_seconds"] = None if ts is None else float(ts) / 60.0
    return rec


def _table(cols: tuple[tuple[str, str, str], ...], rows: list[tuple[str, dict[str, Any] | None]]) -> str:
    head = "| variant | " + " | ".join(c[0] for c in cols) + " |"
    sep = "|---|" + "---|" * len(cols)
    lines = [head, sep]
    for name, row in rows:
        if row is None:
            lines.append(f"| {name} | " + " | ".join("missing" for _ in cols) + " |")
        else:
            lines.append(f"| {name} | " + " | ".join(_fmt(f, row.get(k)) for _, k, f in cols) + " |")
    return "\n".join(lines)


def tables(assets: Path, baseline: Path | None = None) -> str:
    val_rows: list[tuple[str, dict[str, Any] | None]] = []
    unseen_rows: list[tuple[str, dict[str, Any] | None]] = []
    for v in VARIANTS:
        meta_p, ev_p = assets / v / "meta.json", assets / v / "eval_unseen.json"
        val_rows.append((v, _val_row(json.loads(meta_p.read_text())) if meta_p.exists() else None))
        unseen_rows.append((v, json.loads(ev_p.read_text()) if ev_p.exists() else None))
    if baseline is not None:
        unseen_rows.append(("arc fan (baseline)", json.loads(baseline.read_text())))
    return (
        "Validation (held-out campus worlds, K = 20, best epoch):\n\n"
        + _table(VAL_COLS, val_rows)
        + "\n\nHeld-out `unseen` set (K = 200, `semnav evaluate generator`):\n\n"
        + _table(UNSEEN_COLS, unseen_rows)
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("assets", nargs="?", type=Path, default=ASSETS)
    p.add_argument("--baseline", type=Path, default=None, help="an `evaluate generator --baseline` JSON")
    a = p.parse_args(argv)
    print(tables(a.assets, a.baseline))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
