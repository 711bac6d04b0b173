# The paper's static evaluation (Hernández et al. 2024, Section 4 and 5.1; Fig. 4).
#
# Three experiments (person postures E1-E3), two manoeuvres each with the person not moving, identical
# start/goal queries for every planner, 50 runs per planner. Copy this file and edit it to run your own
# scene: `hrieval bench my_scene.yaml`. Every field is documented in docs/campaigns.md.
format: 1
name: paper_static
description: >-
  UR3 with a phone at tool0 next to a seated person; E1 arms relaxed, E2 right arm at maximum frontal
  extension, E3 both arms extended; M1 sweeps over the arms, M2 goes from low to high across them.

robot: ur3                 # ur3, ur3_full_range, ur5, ur10, or a path to a URDF (relative to this file)
attached:                  # boxes rigidly attached to robot links ([] for none)
  - name: phone            # OnePlus 6, back on the flange, screen along tool0 +z
    link: tool0
    size: [0.156, 0.075, 0.008]          # metres
    position: [0.0, 0.0, 0.004]          # box centre in the link frame, metres
    orientation_xyzw: [0.0, 0.0, 0.0, 1.0]

time_limit: 5.0            # seconds per plan (MoveIt's default allowed planning time)
runs: 50                   # runs per experiment x query x planner (hrieval bench --quick: 5)
seed: 0                    # campaign seed; every run's seed is derived from it, the experiment, the
                           # query, the planner and the run index
resolution: 0.015          # distance-grid cell of the collision checker, metres

pipeline:                  # MoveIt's OMPL pipeline around the planner
  simplify: true
  interpolate: true
  distance: l2             # joint distance of length/smoothness: l2 (OMPL) or l1 (MoveIt's numbers)
  smoothness: moveit       # moveit (the paper's code) or ompl

# OMPL planner names (KPIECE is an alias of KPIECE1) or {planner: NAME, label: ..., <parameter>: value}.
# PRM, PRMstar and SPARS stop at their first solution by default; to reproduce the paper's ~10 s for PRM
# (MoveIt lets it grow until the time limit) write {planner: PRM, termination: time_limit}.
planners: [RRT, KPIECE1, SPARS, PRM, RRTConnect]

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
