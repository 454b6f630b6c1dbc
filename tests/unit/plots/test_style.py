"""The figures' style: a label fitted to its room, wrapped or cut with an ellipsis."""

from __future__ import annotations

from trajplan.plots.style import fit_label


def test_fit_label() -> None:
    assert fit_label("elbow_joint", 200.0, 9.0) == ("elbow_joint", False)
    wrapped, cut = fit_label("shoulder_pan_joint", 60.0, 8.0, max_lines=2)
    assert (wrapped, cut) == ("shoulder_pan_\njoint", False)
    short, cut = fit_label("a" * 80, 60.0, 8.0)
    assert cut and "…" in short and short.startswith("a") and len(short) < 80
