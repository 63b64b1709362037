"""``pps-bt pps`` commands and ``pps-bt bench pps``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pps_bt.cli import main
from pps_bt.experiments import bench_pps as bench
from pps_bt.experiments.bench import validate_result


def test_plot_writes_both_figures(tmp_path, capsys):
    import matplotlib.image as mpimg

    assert main(["pps", "plot", "--out", str(tmp_path / "figs"), "--cells", "31"]) == 0
    printed = capsys.readouterr().out.split()
    names = sorted(p.rsplit("/", 1)[-1] for p in printed)
    assert names == ["fig3_3_activation_curve.png", "fig3_4_forearm_volume.png"]
    for name in names:
        img = mpimg.imread(tmp_path / "figs" / name)
        assert img.shape[0] > 400 and img.shape[1] > 600
        assert float(np.std(img[..., :3])) > 0.05  # not a blank canvas


def test_plot_rejects_a_tiny_grid(tmp_path):
    assert main(["pps", "plot", "--out", str(tmp_path), "--cells", "1"]) == 1


def test_crossings_command(capsys, tmp_path):
    assert main(["pps", "crossings"]) == 0
    out = json.loads(capsys.readouterr().out)["crossings"]
    assert out["theta_+0.0"]["skin_to_point_m"] == pytest.approx(0.192, abs=0.005)
    assert out["theta_-0.5"]["skin_to_point_m"] == pytest.approx(0.111, abs=0.005)
    assert out["theta_+1.0"]["apex_to_hand_centre_m"] == pytest.approx(0.330, abs=0.005)
    (tmp_path / "bad.json").write_text("{}")
    assert main(["pps", "crossings", "--rf", str(tmp_path / "bad.json")]) == 1


def test_bench_result_form():
    result = validate_result(bench.run(quick=True, seed=1, trials=1))
    metrics = result["metrics"]
    for S in (1, 15, 100):
        for key in (f"eval_{S}_us", f"eval_{S}_numpy_us", f"eval_{S}_wall_us",
                    f"eval_{S}_numpy_wall_us", f"numba_vs_numpy_{S}_x", f"numba_vs_loop_{S}_x"):
            assert metrics[key] > 0
        assert result["baseline"][f"loop_eval_{S}_us"] > 0
    for key in ("aggregation_us", "aggregation_numpy_us", "pose_us", "pose_numpy_us"):
        assert metrics[key] > 0
    # both backends and the per-pair loop read the same table: identical results
    assert metrics["max_abs_error_vs_loop_pct"] < 1e-7
    assert metrics["max_abs_diff_numba_vs_numpy_pct"] < 1e-10
    config = result["config"]
    assert config["taxels"] == 58 and config["default_backend"] == "numba"
    assert len(config["load_average_1min_start_end"]) == 2
