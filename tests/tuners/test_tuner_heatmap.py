"""The explanatory heatmap: CatBoost surrogate, every pair of numeric tuned hyper-parameters, one HTML."""

import numpy as np

from arlo_dag import Categorical, Integer, Real
from arlo_dag.tuners.heatmap import create_explanatory_heatmap


def test_heatmap_file_with_a_selector(tmp_path, monkeypatch):
    import plotly.graph_objects as go

    figures = []
    to_html = go.Figure.to_html

    def capture(self, *args, **kwargs):
        figures.append(self)
        return to_html(self, *args, **kwargs)

    monkeypatch.setattr(go.Figure, "to_html", capture)
    tuned = {"a": Real(hp_name="a", current_actual_value=0.5, range_of_values=[0, 1], to_mutate=True, obj_name="a"),
             "b": Integer(hp_name="b", current_actual_value=3, range_of_values=[1, 9], to_mutate=True, obj_name="b"),
             "c": Real(hp_name="c", current_actual_value=1.0, range_of_values=[0.1, 10], log=True, to_mutate=True,
                       obj_name="c"),
             "k": Categorical(hp_name="k", current_actual_value="x", possible_values=["x", "y"], to_mutate=True,
                              obj_name="k")}
    rng = np.random.default_rng(0)
    rows = []
    for i in range(30):
        a, b, c, k = rng.uniform(), int(rng.integers(1, 10)), float(rng.uniform(0.1, 10)), str(rng.choice(["x", "y"]))
        rows.append({"trial": i, "status": "complete", "eval_mean": a * b + (k == "x"),
                     "param:a": a, "param:b": b, "param:c": c, "param:k": k})
    rows.append({"trial": 30, "status": "failed", "eval_mean": float("nan"), "param:a": 0.1, "param:b": 2,
                 "param:c": 1.0, "param:k": "x"})
    path = create_explanatory_heatmap(rows, tuned, {"a": 0.9, "b": 9, "c": 1.0, "k": "x"}, str(tmp_path / "h.html"),
                                      grid_points=8)
    html = open(path).read()
    assert "updatemenus" in html
    for label in ("a vs b", "a vs c", "b vs c"):
        assert label in html
    # the surrogate learnt the trials: eval = a * b + (k == 'x') grows along both axes of 'a vs b'
    (fig,) = figures
    assert [t.name for t in fig.data if t.type == "heatmap"] == ["a vs b", "a vs c", "b vs c"]
    assert [t.name for t in fig.data[1:3]] == ["trials", "best trial"]  # the 30 complete trials and the best
    assert len(fig.data[1].x) == 30 and fig.data[2].x == (0.9,) and fig.data[2].y == (9,)
    # plotly.js is not embedded: one shared plotly.min.js next to the page
    assert len(html) < 200_000 and (tmp_path / "plotly.min.js").stat().st_size > 1_000_000
    z = np.asarray(fig.data[0].z, dtype=float)  # rows: b grid, columns: a grid
    assert z.shape == (8, 8) and np.isfinite(z).all()
    assert z[:, -1].mean() > z[:, 0].mean() + 1.0  # a from 0 to 1 at mean b ~5 adds ~5
    assert z[-1, :].mean() > z[0, :].mean() + 1.0  # b from 1 to 9 at mean a ~0.5 adds ~4


def test_an_axis_that_never_varied_is_left_out_with_a_note(tmp_path):
    tuned = {k: Integer(hp_name=k, current_actual_value=3, range_of_values=[1, 20], to_mutate=True, obj_name=k)
             for k in ("a", "b", "n_estimators")}
    rows = [{"trial": i, "status": "complete", "eval_mean": float(i % 5 + i % 3), "param:a": i % 5 + 1,
             "param:b": i % 3 + 1, "param:n_estimators": 10} for i in range(8)]
    path = create_explanatory_heatmap(rows, tuned, {"a": 5, "b": 3, "n_estimators": 10}, str(tmp_path / "h.html"),
                                      grid_points=5)
    html = open(path).read()
    assert "a vs b" in html and "n_estimators vs" not in html and "vs n_estimators" not in html
    assert "&#x27;n_estimators&#x27; took one value in every complete trial (10)" in html


def test_no_heatmap_with_one_numeric_parameter(tmp_path):
    tuned = {"a": Real(hp_name="a", current_actual_value=0.5, range_of_values=[0, 1], to_mutate=True, obj_name="a")}
    rows = [{"trial": i, "status": "complete", "eval_mean": float(i), "param:a": i / 10} for i in range(5)]
    assert create_explanatory_heatmap(rows, tuned, {"a": 0.4}, str(tmp_path / "h.html")) is None
    assert not (tmp_path / "h.html").exists()
