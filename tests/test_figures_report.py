"""Figures stand the robot on its own ground, keep their axes readable; the report has no empty
lines for figure-less models."""

import importlib.util
import warnings

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
import torch  # noqa: E402

import torchrc  # noqa: E402
from torchrc.paper.figures.postures import draw_postures  # noqa: E402

needs_erd = pytest.mark.skipif(importlib.util.find_spec("example_robot_data") is None
                               and importlib.util.find_spec("cmeel") is None,
                               reason="example-robot-data not installed")


@needs_erd
def test_postures_show_the_legs_of_a_robot_rooted_at_the_pelvis():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = torchrc.load_robot("talos")         # root at the pelvis: the soles lie at z < 0
    q = robot.clamp(torch.zeros(2, robot.dof, dtype=robot.dtype))
    pts, _ = robot.skeleton(q)
    assert float(pts[..., 2].min()) < -0.5
    fig = draw_postures(robot, q, torch.zeros(2, 3, dtype=robot.dtype))
    ax = fig.axes[0]
    z0, z1 = ax.get_zlim()
    assert z0 <= float(pts[..., 2].min()) + 1e-9 and z1 >= float(pts[..., 2].max())
    x0, x1 = ax.get_xlim()
    assert x0 <= float(pts[..., 0].min()) and x1 >= float(pts[..., 0].max())


def test_postures_keep_the_asimo_ground_and_name_each_posture(robot):
    q = torch.zeros(3, robot.dof, dtype=robot.dtype)
    fig = draw_postures(robot, q, torch.zeros(2, 3, dtype=robot.dtype),
                        labels=["x-test", "y-test", "z-test"])
    ax = fig.axes[0]
    assert ax.get_zlim()[0] == pytest.approx(0.0, abs=1e-9)   # its root stands on the ground
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["x-test", "y-test", "z-test"]
    assert len(ax.get_xticks()) <= 6 and len(ax.get_zticks()) <= 6
    with pytest.raises(ValueError, match="labels"):
        draw_postures(robot, q, torch.zeros(2, 3, dtype=robot.dtype), labels=["one"])


def _rows(model, error):
    rows = []
    for sweep, params in (("spatial", (0.1, 0.2)), ("tool", (0.05, 0.15))):
        for p in params:
            rows.append({"model": model, "sweep": sweep, "parameter": p, "offset": "default",
                         "seed": 0, "error": error * (1 + p), "error_unclamped": error,
                         "max_error": error})
    return rows


def test_comparison_axis_is_not_stretched_by_the_controller_floor():
    from torchrc.paper.figures.sweeps import plot_model_comparison

    rows = _rows("mlp", 0.01) + _rows("controller", 1e-7)
    fig = plot_model_comparison(rows, ["mlp"])
    for ax in fig.axes:
        bottom = ax.get_ylim()[0]
        assert bottom >= 0.01 * 100 / 3 * 0.99          # a third of the lowest model value
        assert any("floor" in t.get_text() and "axis bottom" in t.get_text()
                   for t in ax.get_legend().get_texts())


def test_report_has_no_empty_lines_for_ensembles(tmp_path):
    from torchrc.paper.report import write_report

    figs = tmp_path / "figures"
    figs.mkdir()
    paths = {}
    for key in ("fig5_bottom_rnn", "fig7_bottom_rnn"):
        paths[key] = figs / f"{key}.png"
        paths[key].write_bytes(b"")
    rows = _rows("mlp", 0.01) + _rows("rnn", 0.01) + _rows("controller", 1e-7)
    text = write_report(tmp_path / "report.md", rows, ["mlp", "rnn", "mlp-ensemble"], {}, paths,
                        seeds=2, quick=True, wall_s=1.0, machine="test").read_text()
    assert "`rnn`: ![" in text
    assert not [line for line in text.splitlines() if line.rstrip().endswith("`:")], text
