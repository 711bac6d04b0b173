// A roslibjs client of the hrieval rosbridge endpoint, run by tests/test_bridge_clients.py and
// tests/test_serve_live.py.
//
//   node tests/node/roslib_client.mjs <port> <roslib1|roslib2> [none|png|cbor] [fake|live]
//
// Connects to ws://127.0.0.1:<port>, subscribes to /hrieval/plan_metrics (std_msgs/String whose data is
// JSON) with the given compression, advertises and publishes /huro_app_circle (std_msgs/Bool) and
// huro_move_robot_metric (geometry_msgs/PoseStamped, no leading slash, as in the paper's app), and exits 0
// once a metrics message arrives (1 on error, 2 after 10 s). It also checks getTopics (/rosapi/topics)
// and that a missing service fails through the error callback.
//
// "live" mode (against the real live loop, `attach_to_bridge`): publishes one reachable tool0 goal with a
// unique stamp, waits (20 s) for the plan whose `goal_stamp` is that stamp (the latched plan of an
// earlier move is skipped), requires it solved, executed and of positive length, counts /joint_states
// messages and the loop states seen, and prints `OK live <flavour> <compression> {json}`.
import { createRequire } from 'node:module';

const [portArg, flavour = 'roslib2', compression = 'none', mode = 'fake'] = process.argv.slice(2);
const url = `ws://127.0.0.1:${Number(portArg)}`;

let ROSLIB;
if (flavour === 'roslib1') {
  // roslib 1.4.1 is CommonJS (and pulls `ws` in itself on node).
  ROSLIB = createRequire(import.meta.url)('roslib1');
} else if (flavour === 'roslib2') {
  // roslib 2.x is ESM-only; on node 20 it imports `ws` because there is no global WebSocket.
  ROSLIB = await import('roslib2');
} else {
  console.error(`unknown flavour ${flavour}; use roslib1 or roslib2`);
  process.exit(1);
}

const fail = (why) => {
  console.error(`FAIL: ${why}`);
  process.exit(1);
};
const limitS = mode === 'live' ? 20 : 10;
setTimeout(() => {
  console.error(`FAIL: no metrics message within ${limitS} s`);
  process.exit(2);
}, limitS * 1000);

const ros = new ROSLIB.Ros({ url });
ros.on('error', (e) => fail(`connection error ${e && e.message ? e.message : e}`));

function live() {
  const stamp = { secs: Math.floor(Date.now() / 1000), nsecs: process.pid % 1000000000 };
  const seen = { joint_states: 0, joint_names: 0, states: [] };
  const metrics = new ROSLIB.Topic({ ros, name: '/hrieval/plan_metrics', messageType: 'std_msgs/String', compression });
  const joints = new ROSLIB.Topic({ ros, name: '/joint_states', messageType: 'sensor_msgs/JointState', compression });
  const state = new ROSLIB.Topic({ ros, name: '/hrieval/loop_state', messageType: 'std_msgs/String', compression });
  const goal = new ROSLIB.Topic({ ros, name: 'huro_move_robot_metric', messageType: 'geometry_msgs/PoseStamped' });
  joints.subscribe((m) => {
    seen.joint_states += 1;
    seen.joint_names = Array.isArray(m.name) ? m.name.length : -1;
    if (!m.header || typeof m.header.stamp?.secs !== 'number') fail(`joint state without a ROS 1 header: ${JSON.stringify(m)}`);
  });
  state.subscribe((m) => seen.states.push(JSON.parse(m.data).status));
  metrics.subscribe((message) => {
    const plan = JSON.parse(message.data);
    const ours = plan.goal_stamp && plan.goal_stamp.secs === stamp.secs && plan.goal_stamp.nsecs === stamp.nsecs;
    if (!ours) return; // the latched plan of an earlier move, or one of the loop's own
    if (plan.status !== 'EXACT' || plan.outcome !== 'completed' || !(plan.length > 0)) {
      fail(`the goal was not reached: ${message.data}`);
    }
    const out = { ...seen, iteration: plan.iteration, status: plan.status, outcome: plan.outcome,
      length: plan.length, tcp_length_m: plan.tcp_length_m, target: plan.target, planner: plan.planner,
      goal_position_m: plan.goal_position_m };
    console.log(`OK live ${flavour} ${compression} ${JSON.stringify(out)}`);
    process.exit(0);
  });
  goal.advertise();
  const pose = {
    header: { seq: 1, stamp, frame_id: 'base_link' },
    pose: { position: { x: 0.25, y: 0.0, z: 0.4 }, orientation: { x: 0, y: 0.7071068, z: 0, w: 0.7071068 } },
  };
  // Ops on one socket are applied in order, so the subscriptions are in place before the goal arrives.
  goal.publish(pose);
}

ros.on('connection', () => {
  if (mode === 'live') {
    live();
    return;
  }
  const metrics = new ROSLIB.Topic({
    ros,
    name: '/hrieval/plan_metrics',
    messageType: 'std_msgs/String',
    compression,
  });
  const circle = new ROSLIB.Topic({ ros, name: '/huro_app_circle', messageType: 'std_msgs/Bool' });
  const goal = new ROSLIB.Topic({
    ros,
    name: 'huro_move_robot_metric',
    messageType: 'geometry_msgs/PoseStamped',
  });
  let seq = 0;
  const pose = () => ({
    header: { seq: seq++, stamp: { secs: Math.floor(Date.now() / 1000), nsecs: 0 }, frame_id: 'base_link' },
    pose: { position: { x: 0.3, y: -0.2, z: 0.4 }, orientation: { x: 0, y: 0, z: 0, w: 1 } },
  });

  metrics.subscribe((message) => {
    const payload = JSON.parse(message.data);
    if (typeof payload.planner !== 'string') fail(`metrics without planner: ${message.data}`);
    ros.getTopics(
      (result) => {
        for (const name of ['/huro_app_circle', 'huro_move_robot_metric', '/hrieval/plan_metrics']) {
          if (!result.topics.includes(name)) fail(`getTopics lacks ${name}: ${JSON.stringify(result)}`);
        }
        const missing = new ROSLIB.Service({ ros, name: '/no_such_service', serviceType: 'std_srvs/Trigger' });
        missing.callService(
          {},
          () => fail('a missing service succeeded'),
          (error) => {
            console.log(`OK ${flavour} ${compression} planner=${payload.planner} error="${error}"`);
            process.exit(0);
          },
        );
      },
      (error) => fail(`getTopics failed: ${error}`),
    );
  });

  circle.advertise();
  goal.advertise();
  circle.publish({ data: true });
  goal.publish(pose());
  // Re-publish until the metrics arrive: ops are ordered on one socket, but keep the test robust.
  setInterval(() => goal.publish(pose()), 250);
});
