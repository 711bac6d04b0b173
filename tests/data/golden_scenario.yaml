# The golden campaign (tests/test_golden_campaign.py): a small static campaign whose stored paths and metric
# rows must not change when the code is refactored. A work budget makes it load-independent (every planner
# stops at its first solution or after 20,000 checked states; the 60 s time limit is only a safety cap).
# Do not edit: the golden file tests/data/golden_campaign.json was made from this scenario.
format: 1
name: golden
robot: ur3
attached:
  - name: phone
    link: tool0
    size: [0.156, 0.075, 0.008]
    position: [0.0, 0.0, 0.004]
    orientation_xyzw: [0.0, 0.0, 0.0, 1.0]
time_limit: 60.0
runs: 2
seed: 7
resolution: 0.015
budget: {states: 20000}
pipeline: {simplify: true, interpolate: true, distance: l2, smoothness: moveit}
planners: [RRT, KPIECE1, SPARS, PRM, RRTConnect, {planner: RRTstar, label: RRTstar_grow, termination: time_limit}]
queries:
  - name: M1
    start: {position: [0.28, 0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
    goal: {position: [0.28, -0.22, 0.45], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
  - name: M2
    start: {position: [0.22, -0.15, 0.15], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
    goal: {position: [0.25, 0.15, 0.50], orientation_xyzw: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]}
experiments:
  - name: E1
    person: {posture: E1, x: 1.05, y: 0.0, yaw: 3.141592653589793, floor_z: -0.75}
  - name: E3
    person: {posture: E3, x: 1.05, y: 0.0, yaw: 3.141592653589793, floor_z: -0.75}
