"""summary.md's table over seeds: mean ± the 95 % confidence interval of Student's t, and the seeds' figure."""
import math

from experiment.plots import plot_seed_distributions
from experiment.report import summary_markdown


def _rows():
    return [dict(world="realistic", scenario="open_sea", controller=c, seed=k, mean_position_error_cm=v,
                 mean_attitude_error_deg=1.0, mean_tilt_error_deg=0.5)
            for c, vals in (("ik", (4.0, 5.0, 9.0)), ("mpc", (1.0, 1.2, 1.4))) for k, v in enumerate(vals, 1)]


def test_seeds_are_summarised_as_mean_and_t_interval(tmp_path):
    md = summary_markdown(_rows(), "cmd")
    line = next(ln for ln in md.splitlines() if ln.startswith("| open_sea | MPC"))
    # mean 1.2, sd 0.2, t(0.975, 2) = 4.3027: half-width 4.3027 * 0.2 / sqrt(3) = 0.497
    assert "| 1.200 ± 0.497 |" in line
    assert "position 80 % lower" in md  # 1.2 against the IK's 6.0
    plot_seed_distributions(_rows(), tmp_path / "fig_seeds.png")
    assert (tmp_path / "fig_seeds.png").stat().st_size > 1000
    assert math.isclose(4.302652729911275 * 0.2 / math.sqrt(3), 0.4968, abs_tol=1e-4)
