"""benchmarks/plant.py runs at a tiny size and reports every row."""

from __future__ import annotations

import json

from benchmarks import plant


def test_run_tiny_and_cli(tmp_path, capsys):
    res = plant.run(quick=True)
    f, p = res["fdyn"], res["plant"]
    assert f["q_end"][0] == 0.0  # joint 1 held
    assert f["sign_model"]["evaluations"] > 0 and f["moreau_q2"] < 0
    assert p["stiff_arm_substeps"] >= 8
    out = tmp_path / "plant.json"
    assert plant.main(["--quick", "--out", str(out)]) == 0
    assert "stick-slip" in capsys.readouterr().out
    assert json.loads(out.read_text())["benchmark"] == "plant"
