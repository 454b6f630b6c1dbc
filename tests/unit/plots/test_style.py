"""The figures' style: a label fitted to its room, wrapped or cut with an ellipsis; text widths measured in the
font in force; a page's panels drawing matplotlib's own ticks."""

from __future__ import annotations

import numpy as np
from matplotlib import rc_context

from trajplan.plots.style import STYLE, _draw_in_view_ticks_only, fit_label, text_width


def test_fit_label() -> None:
    assert fit_label("elbow_joint", 200.0, 9.0) == ("elbow_joint", False)
    wrapped, cut = fit_label("shoulder_pan_joint", 60.0, 8.0, max_lines=2)
    assert (wrapped, cut) == ("shoulder_pan_\njoint", False)
    short, cut = fit_label("a" * 80, 60.0, 8.0)
    assert cut and "…" in short and short.startswith("a") and len(short) < 80


def test_text_width_is_measured_in_the_font_in_force() -> None:
    """The cached width follows rcParams' font: a style that sets another family gets that family's width."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import text_to_path

    text = "shoulder_pan_joint"
    for family in ("DejaVu Sans", "DejaVu Sans Mono", "DejaVu Sans"):  # the third is a hit of the first's entry
        with rc_context({"font.family": family}):
            expected = text_to_path.get_text_width_height_descent(text, FontProperties(size=8.0), ismath=False)[0]
            assert text_width(text, 8.0) == expected, family
    with rc_context({"font.family": "DejaVu Sans Mono"}):
        mono = text_width(text, 8.0)
    assert mono != text_width(text, 8.0)  # the two fonts' widths differ: the cache did not answer for the font


def _drawn_ticks(axis: object) -> tuple[list[tuple[float, str]], str]:
    """The (location, label) of every major tick matplotlib draws on ``axis`` (those in its view), and its offset
    text (the power of ten)."""
    low, high = sorted(axis.get_view_interval())
    slack = 1e-10 * (high - low)  # matplotlib's own tolerance for a tick at the view's end
    ticks = [
        (float(loc), label.get_text())
        for loc, label in zip(axis.get_ticklocs(), axis.get_ticklabels())
        if low - slack <= loc <= high + slack
    ]
    return ticks, axis.get_offset_text().get_text()


def test_page_panels_draw_the_ticks_and_labels_of_matplotlibs_own_locator() -> None:
    """A page's panels build only the ticks in view (`_draw_in_view_ticks_only`): the ticks drawn and their labels
    are those of the same axes with matplotlib's default locator, on views from 1e-7 to 1e5 wide, off zero or
    across it, and on axes whose view holds fewer than two ticks."""
    from matplotlib.figure import Figure

    rng = np.random.default_rng(2026)
    views = [(0.0, 1.0), (-1e-7, 3e-7), (0.95, 1.05), (1.0001, 1.0004), (-2.5e4, 1e5), (3.0, 3.0 + 1e-12)]
    views += [tuple(sorted(rng.uniform(-1.0, 1.0, 2) * 10.0 ** rng.uniform(-7, 5))) for _ in range(60)]
    with rc_context(STYLE):
        for low, high in views:
            fig = Figure(figsize=(7.0, 2.4))
            plain, paged = fig.subplots(2, 1)
            _draw_in_view_ticks_only(paged)
            for ax in (plain, paged):
                ax.plot([0.0, 1.0], [low, high])
                ax.set_ylim(low, high)
            fig.canvas.draw()
            for name in ("xaxis", "yaxis"):
                expected = _drawn_ticks(getattr(plain, name))
                assert _drawn_ticks(getattr(paged, name)) == expected, (name, low, high)
            # and it builds none outside the view but where fewer than two ticks are in it (then all of them)
            in_view = len(_drawn_ticks(paged.yaxis)[0])
            assert len(paged.yaxis.get_ticklocs()) == (in_view if in_view >= 2 else len(plain.yaxis.get_ticklocs()))
