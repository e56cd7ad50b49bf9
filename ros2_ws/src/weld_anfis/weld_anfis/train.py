"""weld-anfis-train: train the ANFIS inverse kinematics of an arm file and report how good it is.

Writes the model file (JSON, see weld_anfis.ik_model) and beside it a report: <stem>.report.json
(training and checking RMSE per epoch and joint, final joint and Cartesian errors on held-out
points of the working volume) and <stem>.report.png (error curves and a map of the Cartesian
error over the working volume at torch height).

    weld-anfis-train --out models/weld_arm_3dof.anfis.json
    weld-anfis-train --arm-file my_arm.yaml --mfs 7 7 2 --epochs 10 --out my_arm.anfis.json
"""

from __future__ import annotations

import os

# One BLAS thread unless the user says otherwise, set before numpy loads OpenBLAS: on a shared
# 2-core machine OpenBLAS's spinning worker threads made the consequent QR six times slower
# (2 epochs: 17.7 s with two threads, 2.7 s with one).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from weld_anfis.errors import AnfisError  # noqa: E402
from weld_anfis.ik_model import (AnfisIK, IKModel, TrainConfig, Volume,  # noqa: E402
                                 random_data, train_ik_model)
from weld_geometry.arm_model import ArmModel, load_arm  # noqa: E402
from weld_geometry.errors import GeometryError  # noqa: E402
from weld_geometry.forward_kinematics import forward_position  # noqa: E402

#: Held-out evaluation points (seeded apart from the checking data).
N_EVAL = 20000
EVAL_SEED = 12345


def evaluate(model: IKModel, arm: ArmModel, n: int = N_EVAL, seed: int = EVAL_SEED) -> dict:
    """Joint and Cartesian errors of the ANFIS alone on n random points of the working volume.

    The working volume is the workspace at torch height without the training margin.
    """
    p, q_ref = random_data(arm, Volume.from_arm(arm), n, seed)
    q = model.predict(p)
    dq = q - q_ref
    cart = np.linalg.norm(forward_position(arm, q) - p, axis=1)
    refined = AnfisIK(model, arm).solve(p, refine_steps=2)
    return {
        'n_points': int(n),
        'joint_rmse_rad': np.sqrt(np.mean(dq ** 2, axis=0)).tolist(),
        'joint_max_rad': np.max(np.abs(dq), axis=0).tolist(),
        'cartesian_rmse_m': float(np.sqrt(np.mean(cart ** 2))),
        'cartesian_max_m': float(np.max(cart)),
        'refined_dls2_max_m': float(np.max(refined.position_error)),
    }


def error_map(model: IKModel, arm: ArmModel, n: int = 121) -> tuple[np.ndarray, ...]:
    """Cartesian error [m] of the ANFIS alone on an n x n grid of the workspace at torch z."""
    vol = Volume.from_arm(arm)
    xs = np.linspace(vol.low[0], vol.high[0], n)
    ys = np.linspace(vol.low[1], vol.high[1], n)
    gx, gy = np.meshgrid(xs, ys, indexing='xy')
    p = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, arm.torch_z)], axis=-1)
    err = np.linalg.norm(forward_position(arm, model.predict(p)) - p, axis=1)
    return xs, ys, err.reshape(gx.shape)


def write_figure(model: IKModel, arm: ArmModel, path: pathlib.Path) -> None:
    """The report PNG: RMSE per epoch (training, checking) and the error map."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_curve, ax_map) = plt.subplots(1, 2, figsize=(12, 4.8))
    for k, hist in enumerate(model.training.get('history', [])):
        epochs = np.arange(1, len(hist['train_rmse_rad']) + 1)
        ax_curve.semilogy(epochs, hist['train_rmse_rad'], '-o', color=f'C{k}', ms=3,
                          label=f'{hist["joint"]} training')
        ax_curve.semilogy(epochs, hist['check_rmse_rad'], '--s', color=f'C{k}', ms=3,
                          label=f'{hist["joint"]} checking')
        ax_curve.axvline(hist['best_epoch'] + 1, color=f'C{k}', lw=0.6, alpha=0.5)
    ax_curve.set_xlabel('epoch')
    ax_curve.set_ylabel('joint RMSE [rad]')
    ax_curve.set_title('hybrid learning (vertical lines: kept epoch)')
    ax_curve.grid(True, which='both', alpha=0.3)
    ax_curve.legend(fontsize=7)
    xs, ys, err = error_map(model, arm)
    mesh = ax_map.pcolormesh(xs * 1e3, ys * 1e3, err * 1e6, shading='auto', cmap='viridis')
    fig.colorbar(mesh, ax=ax_map, label='|FK(q_anfis) - target| [um]')
    ax_map.set_xlabel('x [mm]')
    ax_map.set_ylabel('y [mm]')
    ax_map.set_aspect('equal')
    ax_map.set_title(f'ANFIS-only Cartesian error at z = {arm.torch_z * 1e3:.1f} mm')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    d = TrainConfig()
    parser = argparse.ArgumentParser(
        prog='weld-anfis-train', description=__doc__.split('\n\n')[0],
        epilog='Writes MODEL, MODEL-stem.report.json and MODEL-stem.report.png.')
    parser.add_argument('--arm-file', help='arm description YAML (default: $WELD_ARM_FILE, else '
                        'weld_geometry config/arm.yaml)')
    parser.add_argument('--out', default=None,
                        help='model file to write (default: ./<arm name>.anfis.json)')
    parser.add_argument('--mfs', type=int, nargs=3, default=list(d.n_mfs), metavar=('NX', 'NY',
                        'NZ'), help=f'membership functions on x, y, z (default {d.n_mfs})')
    parser.add_argument('--mf-type', choices=('gauss', 'gbell'), default=d.mf_type)
    parser.add_argument('--width-factor', type=float, default=d.width_factor,
                        help=f'MF width / centre spacing (default {d.width_factor})')
    parser.add_argument('--init', choices=('grid', 'cluster'), default=d.init,
                        help='grid partition (genfis1) or subtractive clustering (genfis2)')
    parser.add_argument('--cluster-radius', type=float, default=d.cluster_radius)
    parser.add_argument('--grid', type=int, nargs=3, default=list(d.grid),
                        metavar=('GX', 'GY', 'GZ'), help=f'training grid (default {d.grid})')
    parser.add_argument('--n-check', type=int, default=d.n_check, help='checking points')
    parser.add_argument('--margin-xy', type=float, default=d.margin_xy,
                        help=f'[m] trained beyond the workspace in x, y (default {d.margin_xy})')
    parser.add_argument('--margin-z', type=float, default=d.margin_z,
                        help=f'[m] trained above/below torch height (default {d.margin_z})')
    parser.add_argument('--epochs', type=int, default=d.epochs)
    parser.add_argument('--step-size', type=float, default=d.step_size,
                        help='initial premise step (0 = least squares only)')
    parser.add_argument('--ridge', type=float, default=d.ridge,
                        help='relative ridge of the consequent least squares')
    parser.add_argument('--seed', type=int, default=d.seed)
    parser.add_argument('--no-figure', action='store_true', help='skip the PNG')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        arm = load_arm(args.arm_file)
        config = TrainConfig(n_mfs=tuple(args.mfs), mf_type=args.mf_type,
                             width_factor=args.width_factor, init=args.init,
                             cluster_radius=args.cluster_radius, grid=tuple(args.grid),
                             n_check=args.n_check, margin_xy=args.margin_xy,
                             margin_z=args.margin_z, epochs=args.epochs,
                             step_size=args.step_size, ridge=args.ridge, seed=args.seed)
        out = pathlib.Path(args.out or f'{arm.name}.anfis.json')
        from tqdm import tqdm
        with tqdm(total=3 * config.epochs, desc='training ANFIS', unit='epoch') as bar:
            def on_epoch(joint, epoch, e_train, e_check):
                bar.set_postfix_str(f'{arm.joint_names[joint]} train {e_train:.2e} '
                                    f'check {e_check:.2e} rad')
                bar.update(1)
            started = time.perf_counter()
            model = train_ik_model(arm, config, on_epoch)
            bar.n = bar.total
            bar.refresh()
        model.training['evaluation'] = evaluate(model, arm)
        model.save(out)
        arm_file = pathlib.Path(arm.source).resolve()
        if arm_file.is_relative_to(pathlib.Path.cwd()):
            arm_file = arm_file.relative_to(pathlib.Path.cwd())
        report = {'model_file': str(out), 'arm_file': str(arm_file), 'arm': arm.name,
                  'geometry': arm.geometry(), 'geometry_hash': arm.geometry_hash(),
                  'train_s': model.training['train_s'],
                  'wall_s': round(time.perf_counter() - started, 3),
                  'config': model.training['config'],
                  'epochs': model.training['history'],
                  'final': model.training['evaluation']}
        stem = out.with_suffix('')
        if stem.suffix == '.anfis':
            stem = stem.with_suffix('')
        report_json = stem.parent / f'{stem.name}.report.json'
        report_json.write_text(json.dumps(report, indent=1) + '\n')
        written = [out, report_json]
        if not args.no_figure:
            report_png = stem.parent / f'{stem.name}.report.png'
            write_figure(model, arm, report_png)
            written.append(report_png)
    except (AnfisError, GeometryError) as exc:
        print(f'weld-anfis-train: {exc}', file=sys.stderr)
        return 2
    ev = model.training['evaluation']
    print(f'trained in {model.training["train_s"]:.1f} s; ANFIS alone on {ev["n_points"]} '
          f'held-out points: Cartesian RMSE {ev["cartesian_rmse_m"] * 1e3:.2e} mm, max '
          f'{ev["cartesian_max_m"] * 1e3:.2e} mm; joint RMSE '
          f'{", ".join(f"{v:.1e}" for v in ev["joint_rmse_rad"])} rad')
    print('wrote ' + ', '.join(str(p) for p in written))
    return 0


if __name__ == '__main__':
    sys.exit(main())
