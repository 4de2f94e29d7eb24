"""The Rerun layout a person opens: workspace, configuration space, activity, joints, metrics.

Sent by the service's view and written into the demo's recording, so the viewer opens laid out
instead of guessing one view for everything: the workspace (metres) and the configuration space
(degrees, hundreds of units across) cannot share a 3D view.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from neuroplan.service.view import rerun_log as paths

# Where the workspace camera starts: beside and above the robot, looking at its shoulder, so
# an arm about a metre and a half across fills the view.
EYE_POSITION = (1.5, -1.8, 1.3)
EYE_TARGET = (0.0, 0.0, 0.5)


def layout(reach_m: float = 1.0) -> rrb.Blueprint:
    """``reach_m``: how far the arm reaches from its base, to frame the workspace camera."""
    scale = max(reach_m, 0.3)
    eye = [c * scale for c in EYE_POSITION]
    target = [c * scale for c in EYE_TARGET]
    workspace = rrb.Spatial3DView(
        origin="world",
        name="workspace (m)",
        eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=[0, 0, 1]),
    )
    cspace = rrb.Spatial3DView(
        origin="cspace",
        contents=[f"/{paths.OCCUPIED}", f"/{paths.JOINT_PATH}"],
        name="configuration space (deg)",
    )
    activity = rrb.TensorView(origin=paths.ACTIVITY, name="log10 activity on the q1 slice")
    joints = rrb.TimeSeriesView(origin="joints", name="joint angles along the motion (deg)")
    metrics = rrb.TimeSeriesView(
        origin="metrics",
        contents=[f"/{paths.METRIC_REPLAN_MS}", f"/{paths.METRIC_ITERATIONS}"],
        name="each change: ms and iterations to its first valid path",
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            workspace,
            rrb.Vertical(cspace, activity, row_shares=[3, 2]),
            rrb.Vertical(joints, metrics, row_shares=[3, 2]),
            column_shares=[5, 3, 3],
        ),
        rrb.TimePanel(timeline=paths.PLAYBACK),  # the arm moving, and its joints with it
        collapse_panels=False,
    )
