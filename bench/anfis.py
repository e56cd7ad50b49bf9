"""Benchmark of the ANFIS inverse kinematics (weld_anfis) against the closed-form IK.

Trains the default model from scratch (timed), then on held-out random points of the working
volume (the workspace under the camera at torch height, not the training margin) measures:
ANFIS-only and DLS-refined Cartesian error |FK(q) - target| (RMSE, max, mm), joint RMSE
against the closed form (rad), throughput of the refined solver (points/s, best of 3 on 100 000
points) and per-seam latency, next to the closed-form weld_kinematics.kinematics.
inverse_position in the same run. The last line is one JSON object.

The machine is shared: timings vary with load (the load average is recorded in the JSON).
Runs with one BLAS thread, as weld-anfis-train does (see weld_anfis/train.py for why).
"""

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from weld_anfis.ik_model import (AnfisIK, IKModel, TrainConfig,  # noqa: E402
                                 default_model_file, solve_seam, train_ik_model)
from weld_geometry.arm_model import load_arm  # noqa: E402
from weld_kinematics.kinematics import inverse_position  # noqa: E402

N_ERROR = 50_000
N_SPEED = 100_000
REFINE_STEPS = 2


def best_of(fn, repeats=3):
    best = float('inf')
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    arm = load_arm()
    load_before = os.getloadavg()[0]
    t = time.perf_counter()
    model = train_ik_model(arm, TrainConfig())
    train_s = time.perf_counter() - t
    committed = IKModel.load(default_model_file(), arm)

    rng = np.random.default_rng(2024)
    p = np.stack([rng.uniform(*arm.workspace_x, N_ERROR), rng.uniform(*arm.workspace_y, N_ERROR),
                  np.full(N_ERROR, arm.torch_z)], axis=-1)
    closed = inverse_position(arm, p)
    assert closed.all_ok, closed.first_failure()
    ik = AnfisIK(model, arm)
    alone = ik.solve(p, refine_steps=0)
    refined = ik.solve(p, refine_steps=REFINE_STEPS)
    committed_alone = AnfisIK(committed, arm).solve(p, refine_steps=0)
    assert alone.all_ok and refined.all_ok, alone.first_failure() or refined.first_failure()
    joint_rmse = np.sqrt(np.mean((alone.q - closed.q) ** 2, axis=0))
    rms_mm = lambda e: float(np.sqrt(np.mean(e ** 2)) * 1e3)  # noqa: E731

    p_speed = np.stack([rng.uniform(*arm.workspace_x, N_SPEED),
                        rng.uniform(*arm.workspace_y, N_SPEED),
                        np.full(N_SPEED, arm.torch_z)], axis=-1)
    t_refined = best_of(lambda: ik.solve(p_speed, REFINE_STEPS))
    t_alone = best_of(lambda: ik.solve(p_speed, 0))
    t_closed = best_of(lambda: inverse_position(arm, p_speed))
    seam = np.array([[0.16, -0.10, arm.plate_surface_z], [0.34, 0.10, arm.plate_surface_z]])
    n_seam = solve_seam(ik, seam, 0.001, REFINE_STEPS, 1e-4).targets.shape[0]
    seam_ms = sorted(best_of(lambda: solve_seam(ik, seam, 0.001, REFINE_STEPS, 1e-4), 1) * 1e3
                     for _ in range(50))

    result = {
        'anfis_rmse_mm': rms_mm(alone.position_error),
        'anfis_max_mm': float(np.max(alone.position_error) * 1e3),
        'refined_rmse_mm': rms_mm(refined.position_error),
        'refined_max_mm': float(np.max(refined.position_error) * 1e3),
        'closed_form_max_mm': float(np.max(closed.residual) * 1e3),
        'committed_model_anfis_rmse_mm': rms_mm(committed_alone.position_error),
        'committed_model_anfis_max_mm': float(np.max(committed_alone.position_error) * 1e3),
        'joint_rmse_rad': joint_rmse.tolist(),
        'points_per_s': N_SPEED / t_refined,
        'anfis_only_points_per_s': N_SPEED / t_alone,
        'closed_form_points_per_s': N_SPEED / t_closed,
        'speed_ratio_closed_form_over_refined': t_refined / t_closed,
        'seam_points': int(n_seam),
        'seam_solve_ms_median': seam_ms[len(seam_ms) // 2],
        'seam_solve_ms_p99': seam_ms[int(0.99 * (len(seam_ms) - 1))],
        'train_s': train_s,
        'n_held_out': N_ERROR,
        'refine_steps': REFINE_STEPS,
        'rules_per_joint': model.joints[0].n_rules,
        'load_avg_1min': [load_before, os.getloadavg()[0]],
        'cpus': os.cpu_count(),
        'blas_threads': os.environ.get('OPENBLAS_NUM_THREADS'),
    }
    print(f'ANFIS alone: RMSE {result["anfis_rmse_mm"]:.2e} mm, max {result["anfis_max_mm"]:.2e}'
          f' mm; +dls({REFINE_STEPS}): max {result["refined_max_mm"]:.2e} mm; closed form max '
          f'{result["closed_form_max_mm"]:.2e} mm')
    print(f'joint RMSE vs closed form: {", ".join(f"{v:.2e}" for v in joint_rmse)} rad')
    print(f'refined {result["points_per_s"]:.0f} points/s, ANFIS alone '
          f'{result["anfis_only_points_per_s"]:.0f}, closed form '
          f'{result["closed_form_points_per_s"]:.0f}; a {n_seam}-point seam in '
          f'{result["seam_solve_ms_median"]:.2f} ms (median); trained in {train_s:.1f} s')
    print(json.dumps(result))


if __name__ == '__main__':
    main()
