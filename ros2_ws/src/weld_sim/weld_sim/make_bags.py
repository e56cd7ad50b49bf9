"""Render the standard scenes into the bags of bags/ (``make bags``), bit for bit reproducibly.

    python -m weld_sim.make_bags --out bags [--only horizontal ...] [--list]

Each bag holds, per frame, ``/camera/image_raw/compressed`` (sensor_msgs/CompressedImage, JPEG
quality 85) or ``/camera/image_raw`` (sensor_msgs/Image bgr8, the one raw bag),
``/camera/camera_info`` (sensor_msgs/CameraInfo of the calibrated camera) and
``/ground_truth/seam`` (weld_msgs/SeamPath, base_link, confidence 1), all with the frame's stamp.
Frames are 0.2 s apart (5 fps), 20 per bag (4 s); the raw bag has 2 frames 1 s apart. Stamps
start at 2025-12-14 08:13:20 UTC (1765700000 s) and each message is logged 2 ms after its
stamp, as a recorder on the camera's machine would. Offered QoS are those of weld_msgs.qos as
DDS discovery reports them to ``ros2 bag record``. Nothing depends on the clock or the
environment, so the same code and pinned packages write the same bytes.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
from typing import Callable

from weld_sim import scene_renderer
from weld_perception.camera_model import CameraModel, fill_camera_info_msg, load_camera_model

T0_NS = 1_765_700_000 * 1_000_000_000        # [ns] first frame's stamp
LOG_DELAY_NS = 2_000_000                      # [ns] stamp -> receive time
CAMERA_FRAME = 'camera_optical_frame'
JPEG_QUALITY = 85


@dataclasses.dataclass(frozen=True)
class BagPlan:
    """One bag: which scene, how many frames, how the images are stored."""

    name: str
    scene: scene_renderer.SceneSpec
    encoding: str = 'jpeg'                    # 'jpeg' (CompressedImage) or 'raw' (bgr8 Image)
    n_frames: int | None = None               # None = scene.n_frames

    @property
    def frames(self) -> int:
        return self.n_frames if self.n_frames is not None else self.scene.n_frames

    @property
    def image_topic(self) -> str:
        from weld_msgs.qos import IMAGE_COMPRESSED, IMAGE_RAW
        return IMAGE_RAW if self.encoding == 'raw' else IMAGE_COMPRESSED


def bag_plans() -> list[BagPlan]:
    """The bags of bags/: every standard scene as JPEG, plus one short raw-image bag."""
    plans = [BagPlan(s.name, s) for s in scene_renderer.standard_scenes()]
    # raw 1.3 MP frames barely compress (sensor noise): 3 MB each, so 2 frames 1 s apart
    raw_scene = dataclasses.replace(scene_renderer.scene_by_name('horizontal'), fps=1.0)
    plans.append(BagPlan('horizontal_raw', raw_scene, 'raw', 2))
    return plans


def stamp_ns(scene: scene_renderer.SceneSpec, frame_index: int) -> int:
    """[ns] the stamp of a frame."""
    return T0_NS + round(frame_index * 1e9 / scene.fps)


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def camera_info_msg(camera: CameraModel, stamp_ns_: int):
    """sensor_msgs/CameraInfo of the calibrated camera (camera_model.fill_camera_info_msg)."""
    from sensor_msgs.msg import CameraInfo
    msg = fill_camera_info_msg(CameraInfo(), camera, CAMERA_FRAME)
    msg.header.stamp = _time_msg(stamp_ns_)
    return msg


def image_msg(frame: scene_renderer.RenderedFrame, stamp_ns_: int, encoding: str):
    """The frame as sensor_msgs/CompressedImage (jpeg) or sensor_msgs/Image (raw bgr8)."""
    from sensor_msgs.msg import CompressedImage, Image
    from weld_perception.image_conversion import fill_compressed_msg, fill_image_msg
    if encoding == 'raw':
        msg = fill_image_msg(Image(), frame.image, 'bgr8')
    else:
        msg = fill_compressed_msg(CompressedImage(), frame.image, 'jpeg', JPEG_QUALITY)
    msg.header.stamp = _time_msg(stamp_ns_)
    msg.header.frame_id = CAMERA_FRAME
    return msg


def write_bag(plan: BagPlan, out_dir: pathlib.Path, camera: CameraModel | None = None,
              on_frame: Callable[[], None] | None = None) -> pathlib.Path:
    """Render one plan into out_dir/<name>.mcap and return its path."""
    from weld_msgs.qos import CAMERA_INFO, GROUND_TRUTH_SEAM, qos_for
    from weld_bags import BagWriter, RecordedQos
    camera = camera or load_camera_model()
    path = pathlib.Path(out_dir) / f'{plan.name}.mcap'
    topics = {plan.image_topic: ('sensor_msgs/msg/CompressedImage' if plan.encoding == 'jpeg'
                                 else 'sensor_msgs/msg/Image'),
              CAMERA_INFO: 'sensor_msgs/msg/CameraInfo',
              GROUND_TRUTH_SEAM: 'weld_msgs/msg/SeamPath'}
    with BagWriter(path, compression='zstd', ros_distro='jazzy') as bag:
        for topic, type_name in topics.items():
            bag.add_topic(topic, type_name, [RecordedQos.from_profile(qos_for(topic), True)])
        for k in range(plan.frames):
            frame = scene_renderer.render_frame(plan.scene, k, camera)
            t = stamp_ns(plan.scene, k)
            log = t + LOG_DELAY_NS
            bag.write_message(plan.image_topic, image_msg(frame, t, plan.encoding), log)
            bag.write_message(CAMERA_INFO, camera_info_msg(camera, t), log)
            bag.write_message(GROUND_TRUTH_SEAM,
                              scene_renderer.ground_truth_msg(frame, _time_msg(t)), log)
            if on_frame is not None:
                on_frame()
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m weld_sim.make_bags',
        description='Render the standard weld scenes into rosbag2-compatible MCAP bags with '
                    'camera images, camera_info and ground-truth seams (deterministic).')
    parser.add_argument('--out', default='bags', help='output folder (default: bags)')
    parser.add_argument('--only', nargs='+', metavar='NAME',
                        help='make only these bags (default: all)')
    parser.add_argument('--list', action='store_true', help='list the bags and exit')
    args = parser.parse_args(argv)
    plans = bag_plans()
    if args.list:
        for p in plans:
            print(f'{p.name:16s} {p.encoding:4s} {p.frames:3d} frames  {p.scene.description}')
        return 0
    if args.only:
        known = {p.name for p in plans}
        unknown = [n for n in args.only if n not in known]
        if unknown:
            parser.error(f'unknown bag(s) {unknown}; known: {sorted(known)}')
        plans = [p for p in plans if p.name in args.only]
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm
    camera = load_camera_model()
    total = 0
    with tqdm(total=sum(p.frames for p in plans), unit='frame', desc='bags') as bar:
        for plan in plans:
            bar.set_postfix_str(plan.name)
            path = write_bag(plan, out, camera, on_frame=lambda: bar.update(1))
            total += path.stat().st_size
            tqdm.write(f'{path}  {path.stat().st_size / 1e6:6.2f} MB  {plan.frames} frames')
    print(f'{len(plans)} bags, {total / 1e6:.2f} MB in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
