"""Benchmark of weld_kinematics: FK, IK, Jacobian throughput and the weld planner.

Baselines in the same run, on the same arm and the same points:
- Robotics Toolbox for Python (roboticstoolbox-python, bench-only dependency): a DHRobot with
  the arm's DH parameters and joint limits; its C++ ``ik_LM`` (position mask, seeded at home),
  ``fkine`` and ``jacob0``. Also a cross-check that our FK and Jacobian equal its.
- A scalar loop: our own functions called once per point.
Then the plan time of a 300 mm seam (1 mm spacing) at the default settings, its measured travel
speed error, and the cost of turning the plan into serialised WeldTrajectory bytes: field by
field with rclpy (message objects, then serialize_message) against trajectory_wire's numpy
encoding that the node publishes. Last, the JointPath -> WeldTrajectory latency through a real
trajectory_planner process over DDS (publisher stamp to raw reception), at 30 Hz.

The last line printed is one JSON object. Timings are medians of repeats on a shared, loaded
2-core machine: expect noise of tens of percent.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time

import numpy as np
from tqdm import tqdm

from weld_geometry.arm_model import ArmModel, load_arm
from weld_geometry.forward_kinematics import forward_position
from weld_kinematics.kinematics import inverse_position, jacobian
from weld_kinematics.trajectory_planner import PlannerConfig, plan_weld


def timed(fn, repeats: int) -> float:
    """Median wall time [s] of fn() over repeats."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def workspace_points(arm: ArmModel, n: int, seed: int = 0) -> np.ndarray:
    """n torch positions [m] spread over the plate area under the camera, at welding height."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(*arm.workspace_x, n), rng.uniform(*arm.workspace_y, n),
                     np.full(n, arm.torch_z)], axis=-1)


def rtb_robot(arm: ArmModel):
    import roboticstoolbox as rtb
    limits = list(zip(arm.lower_limits, arm.upper_limits))
    return rtb.DHRobot([rtb.RevoluteDH(d=arm.d1, a=0.0, alpha=np.pi / 2, qlim=limits[0]),
                        rtb.RevoluteDH(d=0.0, a=arm.a2, alpha=0.0, qlim=limits[1]),
                        rtb.RevoluteDH(d=0.0, a=arm.a3, alpha=0.0, qlim=limits[2])],
                       name=arm.name)


def seam_300mm(arm: ArmModel) -> np.ndarray:
    """A 300 mm diagonal seam across the workspace, points 1 mm apart [m]."""
    direction = np.array([0.16, 0.22, 0.0]) / np.hypot(0.16, 0.22)
    start = np.array([0.25, 0.0, arm.torch_z]) - 0.15 * direction
    return start + np.linspace(0.0, 0.3, 301)[:, None] * direction


def node_latency(arm: ArmModel, seam_q: np.ndarray, frames: int) -> dict[str, float | int]:
    """JointPath -> WeldTrajectory latency [ms] through a real trajectory_planner process.

    Publishes the seam's JointPath at 30 Hz, stamped at publication, with publish_unchanged so
    every one is planned; receives the WeldTrajectory raw and reads its stamp without
    deserialising the ~4400 points (weld_msgs.cdr.header_stamp).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from trajectory_msgs.msg import JointTrajectoryPoint
    from weld_msgs.msg import JointPath, WeldTrajectory
    from weld_msgs.cdr import header_stamp
    from weld_msgs.qos import JOINT_PATH, TRAJECTORY, qos_for

    # The test harness's domain claim, so a concurrent test run never hears this one.
    from weld_supervisor.ros_domain import claim_domain_id
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    exe = shutil.which('trajectory_planner')
    if exe is None:
        return {'node_latency': 'not measured: trajectory_planner not on PATH (tools/env.sh)'}
    proc = subprocess.Popen([sys.executable, exe, '--ros-args', '-p', 'publish_unchanged:=true',
                             '--log-level', 'warn'], env=env, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_kinematics', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latencies: list[float] = []

    def on_raw(data: bytes) -> None:
        sec, nsec = header_stamp(data)
        latencies.append((node.get_clock().now().nanoseconds - (sec * 10 ** 9 + nsec)) * 1e-6)

    try:
        node.create_subscription(WeldTrajectory, TRAJECTORY, on_raw, qos_for(TRAJECTORY),
                                 raw=True)
        pub = node.create_publisher(JointPath, JOINT_PATH, qos_for(JOINT_PATH))
        msg = JointPath(joint_names=arm.joint_names, solver='bench',
                        points=[JointTrajectoryPoint(positions=r.tolist()) for r in seam_q])
        deadline = time.monotonic() + 60.0
        while not latencies and time.monotonic() < deadline:   # discovery and start-up
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.5)
        latencies.clear()
        for _ in tqdm(range(frames), desc='node latency', leave=False, mininterval=1.0):
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            frame_end = time.monotonic() + 1.0 / 30.0
            while time.monotonic() < frame_end:
                executor.spin_once(timeout_sec=0.002)
        drain = time.monotonic() + 0.5
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        context.try_shutdown()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    lat = np.array(latencies)
    if len(lat) == 0:
        return {'node_latency': 'not measured: no WeldTrajectory received'}
    return {'node_frames_sent': frames, 'node_frames_received': len(lat),
            'node_latency_p50_ms': float(np.percentile(lat, 50)),
            'node_latency_p99_ms': float(np.percentile(lat, 99))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--points', type=int, default=200_000,
                        help='points for the vectorised runs (default 200000)')
    parser.add_argument('--baseline-points', type=int, default=1000,
                        help='points for ik_LM and the scalar loops (default 1000)')
    parser.add_argument('--repeats', type=int, default=5, help='repeats per timing')
    parser.add_argument('--frames', type=int, default=90,
                        help='JointPaths sent to the node process at 30 Hz (0: skip)')
    args = parser.parse_args()

    arm = load_arm()
    p = workspace_points(arm, args.points)
    q = inverse_position(arm, p).q
    nb = args.baseline_points
    pb, qb = p[:nb], q[:nb]

    out: dict[str, float | int | str] = {'points': args.points, 'baseline_points': nb}
    t_fk = timed(lambda: forward_position(arm, q), args.repeats)
    t_ik = timed(lambda: inverse_position(arm, p), args.repeats)
    t_jac = timed(lambda: jacobian(arm, q), args.repeats)
    out['fk_points_per_s'] = args.points / t_fk
    out['ik_points_per_s'] = args.points / t_ik
    out['jacobian_points_per_s'] = args.points / t_jac

    def scalar(fn, data):
        for row in tqdm(data, desc=f'scalar {fn.__name__}', leave=False, mininterval=1.0):
            fn(arm, row)
    t_fk_scalar = timed(lambda: scalar(forward_position, qb), 1)
    t_ik_scalar = timed(lambda: scalar(inverse_position, pb), 1)
    t_jac_scalar = timed(lambda: scalar(jacobian, qb), 1)
    out['fk_ratio_vs_scalar'] = out['fk_points_per_s'] / (nb / t_fk_scalar)
    out['ik_ratio_vs_scalar'] = out['ik_points_per_s'] / (nb / t_ik_scalar)
    out['jacobian_ratio_vs_scalar'] = out['jacobian_points_per_s'] / (nb / t_jac_scalar)

    robot = rtb_robot(arm)
    import roboticstoolbox as rtb
    out['rtb_version'] = rtb.__version__
    targets = forward_position(arm, qb)
    poses = np.broadcast_to(np.eye(4), (nb, 4, 4)).copy()
    poses[:, :3, 3] = targets
    mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    solutions = []

    def run_ik_lm():
        solutions.clear()
        for pose in tqdm(poses, desc='rtb ik_LM', leave=False, mininterval=1.0):
            solutions.append(robot.ik_LM(pose, q0=arm.home_position, mask=mask))
    t_lm = timed(run_ik_lm, 1)
    tight = []

    def run_ik_lm_tight():   # to the same accuracy class as the closed form (< 1 um)
        tight.clear()
        for pose in tqdm(poses, desc='rtb ik_LM tol 1e-14', leave=False, mininterval=1.0):
            tight.append(robot.ik_LM(pose, q0=arm.home_position, mask=mask, tol=1e-14))
    t_lm_tight = timed(run_ik_lm_tight, 1)
    out['rtb_ik_lm_tight_points_per_s'] = nb / t_lm_tight
    q_tight = np.array([s.q for s in tight])
    ok_tight = np.array([bool(s.success) for s in tight])
    out['rtb_ik_lm_tight_success_rate'] = float(ok_tight.mean())
    out['rtb_ik_lm_tight_max_position_error_m'] = float(np.max(np.linalg.norm(
        forward_position(arm, q_tight[ok_tight]) - forward_position(arm, qb[ok_tight]), axis=1)))
    out['rtb_ik_lm_points_per_s'] = nb / t_lm
    out['ratio_vs_rtb_ik_lm'] = out['ik_points_per_s'] / out['rtb_ik_lm_points_per_s']
    out['ratio_vs_rtb_ik_lm_tight'] = out['ik_points_per_s'] / out['rtb_ik_lm_tight_points_per_s']
    q_lm = np.array([s.q for s in solutions])
    ok_lm = np.array([bool(s.success) for s in solutions])
    out['rtb_ik_lm_success_rate'] = float(ok_lm.mean())
    out['rtb_ik_lm_max_position_error_m'] = float(np.max(np.linalg.norm(
        forward_position(arm, q_lm[ok_lm]) - targets[ok_lm], axis=1)))
    ours = inverse_position(arm, targets)
    out['ik_success_rate'] = float(ours.success.mean())
    out['ik_max_position_error_m'] = float(np.nanmax(ours.residual))
    # Same branch as ik_LM found from the home seed?
    out['ik_agrees_with_rtb_ik_lm_rad'] = float(np.max(np.abs(q_lm[ok_lm] - ours.q[ok_lm])))

    t_fk_rtb = timed(lambda: [robot.fkine(row) for row in qb[:200]], 1)
    out['rtb_fkine_points_per_s'] = 200 / t_fk_rtb
    fk_rtb = np.array([robot.fkine(row).t for row in qb[:200]])
    jac_rtb = np.array([robot.jacob0(row)[:3] for row in qb[:200]])
    out['fk_max_diff_vs_rtb_m'] = float(np.max(np.abs(fk_rtb - forward_position(arm, qb[:200]))))
    out['jacobian_max_diff_vs_rtb'] = float(np.max(np.abs(jac_rtb - jacobian(arm, qb[:200]))))

    seam_q = inverse_position(arm, seam_300mm(arm)).q
    config = PlannerConfig()
    plan = plan_weld(arm, seam_q, config)
    out['plan_ms'] = 1e3 * timed(lambda: plan_weld(arm, seam_q, config), 4 * args.repeats)
    out['plan_points'] = len(plan.time)
    out['plan_duration_s'] = plan.duration
    out['seam_length_m'] = plan.seam_length
    out['travel_speed'] = plan.travel_speed
    out['speed_error_pct'] = 100.0 * plan.speed_error()
    fast = plan_weld(arm, seam_q, config, travel_speed=0.5)
    out['lowered_travel_speed_for_0.5'] = fast.travel_speed
    out['lowered_speed_error_pct'] = 100.0 * fast.speed_error()

    try:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Header
        from weld_kinematics.trajectory_planner_node import plan_to_message
        out['message_build_ms'] = 1e3 * timed(lambda: plan_to_message(plan, arm, Header()),
                                              args.repeats)
        msg = plan_to_message(plan, arm, Header())
        out['message_serialize_ms'] = 1e3 * timed(lambda: serialize_message(msg), args.repeats)
        from weld_kinematics.trajectory_wire import encode_weld_trajectory
        out['message_bytes'] = len(encode_weld_trajectory(plan, arm.joint_names, 0, 0))
        out['wire_encode_ms'] = 1e3 * timed(
            lambda: encode_weld_trajectory(plan, arm.joint_names, 0, 0), 4 * args.repeats)
        out['wire_encode_ratio_vs_rclpy'] = (out['message_build_ms']
                                             + out['message_serialize_ms']) / out['wire_encode_ms']
    except ImportError as exc:   # run outside the ROS environment
        out['message_build_ms'] = f'not measured: {exc}'
    if args.frames:
        out.update(node_latency(arm, seam_q, args.frames))

    for key, value in out.items():
        print(f'{key:36s} {value:.6g}' if isinstance(value, float) else f'{key:36s} {value}')
    print(json.dumps({k: (float(f'{v:.6g}') if isinstance(v, float) else v)
                      for k, v in out.items()}))


if __name__ == '__main__':
    main()
