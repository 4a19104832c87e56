"""The canonical square's chart: a gapless grid of click cells over [-1, 1]², no axes, exact size."""

from __future__ import annotations

from study.app.square import GRID, SELECTION, picked_point, square_chart


def test_square_spec_has_click_grid_without_axes() -> None:
    spec = square_chart([(0.2, -0.4)], size=300).to_dict()
    assert spec["autosize"]["type"] == "none" and spec["width"] == 300 and spec["height"] == 300
    grid = spec["layer"][0]
    assert grid["mark"]["type"] == "rect"
    assert grid["encoding"]["x"]["axis"] is None and grid["encoding"]["y"]["axis"] is None
    assert grid["data"]["sequence"]["stop"] == GRID * GRID
    param = spec["params"][0]
    assert param["name"] == SELECTION and param["select"]["fields"] == ["zx", "zy"]
    assert param["views"] == [grid["name"]]  # clicks are taken on the grid layer
    calc = [t["calculate"] for t in grid["transform"]]
    assert f"(datum.i % {GRID}) * 2 / {GRID - 1} - 1" in calc  # cell centres span exactly [-1, 1]
    assert len(spec["layer"]) == 3  # grid, previous-click dots, their numbers
    assert list(spec["datasets"].values())[0] == [{"zx": 0.2, "zy": -0.4, "n": "1"}]


def test_picked_point_reads_streamlit_selection_state() -> None:
    assert picked_point({"selection": {SELECTION: [{"zx": 0.5, "zy": -0.25}]}}) == (0.5, -0.25)
    assert picked_point({"selection": {SELECTION: {}}}) is None
    assert picked_point(None) is None
    assert picked_point({"selection": {SELECTION: [{"zx": "bad"}]}}) is None
