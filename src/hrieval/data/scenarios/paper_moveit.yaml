# The paper's static evaluation as MoveIt ran it (Hernandez et al. 2024, Section 5.1, Table 1).
#
# The same scene, queries, planners and runs as paper_static.yaml, with what MoveIt's benchmark did
# differently from hrieval's defaults:
#   * distance l1: MoveIt's RobotState::distance (sum of |dq|), which its BenchmarkExecutor uses for the
#     logged path length and smoothness;
#   * PRM and SPARS grow their roadmap until the time limit, as MoveIt's OMPL interface runs them (the
#     path-length objective with threshold 0 is never satisfied);
#   * time_limit 10 s: moveit_ros_benchmarks' default `timeout` (BenchmarkOptions.cpp); the paper reports
#     PRM and SPARS at about 10 s, their whole budget, and does not state another limit.
# docs/results/paper.md compares both scenarios with the paper's Table 1 cell by cell.
format: 1
name: paper_moveit
description: >-
  paper_static with MoveIt's benchmark settings: L1 joint distance for length and smoothness, PRM and
  SPARS to the time limit, 10 s allowed planning time.

robot: ur3                 # ur3, ur3_full_range, ur5, ur10, or a path to a URDF (relative to this file)
attached:                  # boxes rigidly attached to robot links ([] for none)
  - name: phone            # OnePlus 6, back on the flange, screen along tool0 +z
    link: tool0
    size: [0.156, 0.075, 0.008]          # metres
    position: [0.0, 0.0, 0.004]          # box centre in the link frame, metres
    orientation_xyzw: [0.0, 0.0, 0.0, 1.0]

time_limit: 10.0           # seconds per plan (moveit_ros_benchmarks' default timeout)
runs: 50                   # runs per experiment x query x planner (hrieval bench --quick: 5)
seed: 0                    # campaign seed; every run's seed is derived from it, the experiment, the
                           # query, the planner and the run index
resolution: 0.015          # distance-grid cell of the collision checker, metres

pipeline:                  # MoveIt's OMPL pipeline around the planner
  simplify: true
  interpolate: true
  distance: l1             # MoveIt's RobotState::distance, as its benchmark logged length and smoothness
  smoothness: moveit       # moveit (the paper's code) or ompl

# PRM and SPARS as MoveIt runs them: until the time limit (labels stay the planners' names).
planners:
  - RRT
  - KPIECE1
  - {planner: SPARS, termination: time_limit}
  - {planner: PRM, termination: time_limit}
  - RRTConnect

# Shared by every experiment below that gives no `queries` of its own. A start or goal is a tool0 pose
# {position: [x, y, z], orientation_xyzw: [x, y, z, w]} in the robot base frame (metres), or a joint state
# {joints: [q1, ..., q6]} in rad. A pose start becomes the valid IK solution closest to HOME; a pose goal
# stays a pose goal (solved through IK by the planner, as in MoveIt), with optional position_tolerance (m)
# and orientation_tolerance (rad).
queries:
  - name: M1
    description: sweep over the arms, from the person's right-hand side to the left, 0.45 m above the table
    start: {position: [0.28, 0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
    goal: {position: [0.28, -0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
  - name: M2
    description: from low in front of the base (0.15 m) up to 0.50 m on the other side, across the arms
    start: {position: [0.22, -0.15, 0.15], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
    goal: {position: [0.25, 0.15, 0.50], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}

# The person frame: origin on the floor under the torso axis; x, y its world position (m), yaw its
# heading (rad; pi = facing the robot), floor_z the floor below the table top (m).
experiments:
  - name: E1
    description: arms relaxed
    person: {posture: E1, x: 1.05, y: 0.0, yaw: 3.141592653589793, floor_z: -0.75}
  - name: E2
    description: right arm at maximum frontal extension
    person: {posture: E2, x: 1.05, y: 0.0, yaw: 3.141592653589793, floor_z: -0.75}
  - name: E3
    description: both arms extended
    person: {posture: E3, x: 1.05, y: 0.0, yaw: 3.141592653589793, floor_z: -0.75}
