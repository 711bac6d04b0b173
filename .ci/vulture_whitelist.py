"""Names vulture reports as unused that are not dead code (read by vulture with the paths of
``[tool.vulture]`` in pyproject.toml; run ``vulture`` from the repository root).

Every entry says why it stays. Anything vulture reports that is not here is dead: remove it rather than add it
here. Regenerate candidates with ``vulture --make-whitelist`` and judge each one.
"""

# ruff: noqa
# fmt: off
_ = object()

# --- fields of returned records and stats: read by callers, asdict(), the store or the report -----------------
simplify_time_s  # campaign.problems.ProblemOutcome
elapsed_s  # campaign.runner.Progress
runs_per_series  # campaign.runner.CampaignSummary
goal_displacement_reason  # live.records.LivePlanRecord (stored)
stages_s  # live.scene.SceneUpdate
searches, solutions, motion_checks, initial_cost, first_solution_time_s  # planning.aorrtc.AORRTCStats
strategy  # planning.prm.PRMParameters
last_query_time_s, consecutive_failures  # planning.prm.PRMStats / planning.spars.SparsStats
experiment_info  # report.analysis.CampaignReport
tpix_sep  # report.dynamic.DynamicReport
metrics_available  # report.recommend.Recommendation
residual  # robot.ik.IKSolutions
covered_fraction  # robot.spherized.Coverage
passive_joints  # robot.srdf.Srdf
frame_transforms, joint_tolerance  # scene.moveit: fields of a parsed PlanningScene / MotionPlanRequest
status_errors, callback_dropped  # server.config.BridgeStats
created_at  # store.db.CampaignInfo
finished_at  # store.dynamic.DynamicRunInfo

# --- closed choices written as Literal types (documentation and annotations) ---------------------------------
Input  # live.session
DepthModeName  # perception.camera
StepKind  # perception.motion
Posture  # scene.person
Objective  # report.recommend.Recommendation

# --- OMPL's status enum, complete (PlanStatus values 0..9) ----------------------------------------------------
UNKNOWN, ABORT  # planning.result.PlanStatus

# --- called by name or by a protocol ---------------------------------------------------------------------------
__getattr__  # live/__init__.py, perception/__init__.py: lazy module attributes (PEP 562)
_.unadvertise_service  # server.bridge.BridgeServer: documented API (docs/rosbridge.md)
_._op_auth, _._op_set_level, _._op_status, _._op_advertise, _._op_unadvertise  # server.broker: "_op_" + op
_._op_publish, _._op_subscribe, _._op_unsubscribe, _._op_advertise_service  # (rosbridge v2 ops)
_._op_unadvertise_service, _._op_call_service, _._op_service_response, _._op_fragment
load_planning_scene, load_motion_request  # scene.moveit: documented API (docs/robots.md)

# --- attributes another library reads -----------------------------------------------------------------------------
_._action_max_length  # cli.py: argparse's HelpFormatter option column
_.lifetime  # ros.markers, tests/_ros_cell.py: a visualization_msgs/Marker field
_._tf_listener  # ros.node: the tf2 listener must stay referenced to keep receiving
_.isolation_level, _.row_factory  # store.schema: sqlite3.Connection settings
_.current_position, _.max_velocity, _.max_acceleration, _.max_jerk  # benchmarks/bench_live.py: ruckig inputs
_.min_distance  # collision.clearance_geometry.distance_below: coal.DistanceResult bound its BVH traversal prunes with
