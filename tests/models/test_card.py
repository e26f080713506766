"""The model card's tables come from the checkpoints' JSON files, and missing variants say so."""

import json
from pathlib import Path

from semnav.train.card import main, tables


def test_tables_from_json(tmp_path: Path, capsys) -> None:
    (tmp_path / "campus").mkdir()
    meta = {
        "epochs_done": 20,
        "best_epoch": 17,
        "train_seconds": 1200.0,
        "best_record": {"val_minade": 1.234},
    }
    (tmp_path / "campus" / "meta.json").write_text(json.dumps(meta))
    (tmp_path / "campus" / "eval_unseen.json").write_text(json.dumps({"min_ade_m": 2.5, "ntr_pct": 30.25}))
    text = tables(tmp_path)
    campus = [line for line in text.splitlines() if line.startswith("| campus |")]
    assert campus[0].startswith("| campus | 17 | 20.0 | 1.23 |")
    assert "| 2.50 |" in campus[1] and "| 30.2 |" in campus[1]
    assert "| basel | missing |" in text and "| nocol | missing |" in text
    assert main([str(tmp_path)]) == 0
    assert "| campus | 17 |" in capsys.readouterr().out
