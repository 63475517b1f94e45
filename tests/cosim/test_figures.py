"""The figures: view chosen from the robot, snapshots over the motion, base outline, distinct
colours, animation; each drawn from what the result has."""

import numpy as np
import pytest
from PIL import Image

from cosim import plots
from cosim.master import simulate


@pytest.fixture(scope="module")
def paper_run(real_builds):
    return simulate(real_builds["paper"] / "uvms_rac.ssp", stop_time=12.0)


@pytest.fixture(scope="module")
def dual_run(real_builds):
    return simulate(real_builds["dual_6dof"] / "uvms_rac.ssp", stop_time=2.0, coupling="jacobi")


def test_planar_robot_is_drawn_in_its_plane(paper_run):
    scene = plots.Scene(paper_run)
    assert [view[:2] for view in scene.view] == [(0, 2)]
    assert set(scene.chains) == {"arm_R", "arm_L"} and len(scene.chains["arm_R"]) == 3   # 2 joints, tip


def test_spatial_robot_gets_a_side_and_a_top_view(dual_run):
    assert [view[:2] for view in plots.Scene(dual_run).view] == [(0, 2), (0, 1)]


def test_snapshots_spread_over_the_motion(paper_run):
    """The paper scenario moves for 10 s of the 12: no snapshot after the motion has ended, and
    no two snapshots alike."""
    s = paper_run.signals
    rows = plots.motion_rows(s)
    assert len(rows) == plots.SNAPSHOTS and s["time"][rows[0]] == 0
    assert 9.5 <= s["time"][rows[-1]] <= 10.2
    tips = np.column_stack([s["arm_R.tip.position[1]"], s["arm_R.tip.position[3]"]])[rows]
    assert np.min(np.linalg.norm(np.diff(tips, axis=0), axis=1)) > 1e-3


def test_base_outline_is_the_cylinder_silhouette(paper_run):
    scene = plots.Scene(paper_run)
    outline = scene.base_outline(0, [0, 2])
    width, height = np.ptp(outline, axis=0)
    # the paper base at rest: its length along x, its diameter along z
    assert width == pytest.approx(scene.length, rel=1e-9) and height == pytest.approx(scene.diameter, rel=1e-9)


def test_eighteen_curves_get_eighteen_colours():
    assert len(set(plots._colours(18))) == 18


def test_every_figure_and_the_animation(dual_run, tmp_path):
    written = plots.plot_all(dual_run, tmp_path, animate=True, log_errors=True)
    assert [p.name for p in written] == ["fig3a_motion.png", "fig3b_time_history.png", "fig3c_inputs.png",
                                         "motion.gif"]
    with Image.open(tmp_path / "motion.gif") as gif:
        assert gif.n_frames > 20
