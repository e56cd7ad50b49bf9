"""weld-seam: detect on image files (JSON, overlay, calibration, EXIF orientation), calibrate."""

import json
import struct
import subprocess
import sys

import cv2
import numpy as np
import pytest

from weld_sim import scene_renderer as sr
from weld_perception.camera_model import load_camera_model, save_calibration
from weld_perception.seam_cli import main, read_image


def plates_image(h=480, w=640):
    """Two plates on a table, a 6 px dark gap along the image rows, plates end at u 140..500."""
    img = np.full((h, w), 70, np.uint8)
    img[100:380, 140:500] = 150
    img[237:243, 140:500] = 15
    return cv2.GaussianBlur(img, (3, 3), 0.7)


def with_exif_orientation(jpeg: bytes, orientation: int) -> bytes:
    """The JPEG with an APP1 Exif segment holding only the Orientation tag."""
    tiff = b'II*\x00' + struct.pack('<I', 8) + struct.pack('<H', 1) + \
        struct.pack('<HHII', 0x0112, 3, 1, orientation) + struct.pack('<I', 0)
    payload = b'Exif\x00\x00' + tiff
    app1 = b'\xff\xe1' + struct.pack('>H', len(payload) + 2) + payload
    assert jpeg[:2] == b'\xff\xd8'
    return jpeg[:2] + app1 + jpeg[2:]


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_detect_json_with_calibration_and_overlay(tmp_path, capsys):
    frame = sr.render_frame(sr.scene_by_name('horizontal'), 0)
    image = tmp_path / 'cell.png'
    cv2.imwrite(str(image), frame.image)
    calib = save_calibration(load_camera_model(), tmp_path / 'calibration.yaml')
    overlay = tmp_path / 'overlay.png'
    code, out, _ = run(capsys, 'detect', str(image), '--json', '--calibration', str(calib),
                       '--overlay', str(overlay))
    assert code == 0
    record = json.loads(out.strip().splitlines()[0])
    assert record['found'] and record['orientation'] == 'horizontal'
    assert len(record['endpoints_px']) == 4 and len(record['polyline_px']) >= 2
    assert record['gap_m'] == pytest.approx(frame.gap_m, abs=0.3e-3)
    assert record['length_m'] == pytest.approx(0.160, abs=0.004)
    assert cv2.imread(str(overlay)).shape == frame.image.shape


def test_negative_and_unreadable_images(tmp_path, capsys):
    blank = tmp_path / 'blank.png'
    cv2.imwrite(str(blank), np.full((300, 400), 120, np.uint8))
    code, out, _ = run(capsys, 'detect', str(blank), str(tmp_path / 'missing.jpg'), '--json')
    lines = [json.loads(line) for line in out.strip().splitlines()]
    assert not lines[0]['found'] and 'uniform' in lines[0]['reason']
    assert 'cannot read' in lines[1]['error']
    assert code == 1


@pytest.mark.parametrize('ext', ['.jpg', '.png'])
def test_truncated_or_corrupt_file_is_an_error_not_half_a_seam(tmp_path, capsys, ext):
    ok, data = cv2.imencode(ext, plates_image())
    data = data.tobytes()
    whole, cut, garbage = tmp_path / f'whole{ext}', tmp_path / f'cut{ext}', tmp_path / 'x.jpg'
    whole.write_bytes(data)
    cut.write_bytes(data[:len(data) // 2])
    garbage.write_bytes(data[:2] + bytes(range(256)) * 4)
    # OpenCV itself decodes the half JPEG (grey rows): the CLI must notice
    code, out, _ = run(capsys, 'detect', str(whole), str(cut), str(garbage), '--json')
    records = [json.loads(line) for line in out.strip().splitlines()]
    assert records[0]['found'] and 'error' not in records[0]
    for record, path in zip(records[1:], (cut, garbage)):
        assert not record['found'] and str(path) in record['error']
        assert 'endpoints_px' not in record
    assert 'truncated' in records[1]['error']
    assert code == 1
    code, out, _ = run(capsys, 'detect', str(cut))
    assert code == 1 and 'error' in out and str(cut) in out


def test_detect_help_states_the_error_rule(capsys):
    with pytest.raises(SystemExit):
        main(['detect', '--help'])
    assert 'truncated' in capsys.readouterr().out


def test_jpeg_exif_orientation_is_honoured(tmp_path, capsys):
    ok, jpeg = cv2.imencode('.jpg', plates_image(), [cv2.IMWRITE_JPEG_QUALITY, 95])
    path = tmp_path / 'phone.jpg'
    path.write_bytes(with_exif_orientation(jpeg.tobytes(), 6))   # 6: rotate 90 deg clockwise
    code, out, _ = run(capsys, 'detect', str(path), '--json')
    record = json.loads(out)
    assert (record['width'], record['height']) == (480, 640)     # shown upright
    assert record['found'] and record['orientation'] == 'vertical', record


def test_a_12_bit_camera_png_is_read_with_its_contrast(tmp_path, capsys):
    """Mono12 data in 16-bit pixels (values up to 4095): divided by 256 it was a black image
    of 16 grey levels (and the seam in a real photo so stored was lost)."""
    image = plates_image()
    path = tmp_path / 'mono12.png'
    cv2.imwrite(str(path), image.astype(np.uint16) * 16)
    assert np.array_equal(read_image(str(path)), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    code, out, _ = run(capsys, 'detect', str(path), '--json')
    assert code == 0 and json.loads(out)['found'], out


def test_human_readable_output_and_paper_baseline(tmp_path, capsys):
    path = tmp_path / 'p.png'
    cv2.imwrite(str(path), plates_image())
    code, out, _ = run(capsys, 'detect', str(path))
    assert code == 0 and 'seam horizontal' in out
    code, out, _ = run(capsys, 'detect', str(path), '--paper', '--json')
    assert json.loads(out)['detector'] == 'paper'


def test_calibrate_rectangle_command(tmp_path, capsys):
    img = np.full((600, 800), 50, np.uint8)
    cv2.rectangle(img, (200, 150), (699, 449), 210, -1)          # 500 x 300 px
    path = tmp_path / 'rect.png'
    cv2.imwrite(str(path), img)
    code, out, _ = run(capsys, 'calibrate', 'rectangle', str(path), '--dx-mm', '100',
                       '--dy-mm', '60', '--dz-mm', '500')
    result = json.loads(out)
    assert code == 0
    assert result['mm_per_px_x'] == pytest.approx(0.2, rel=0.01)
    assert result['mm_per_px_y'] == pytest.approx(0.2, rel=0.01)


def test_calibrate_plate_writes_a_calibration_file(tmp_path, capsys):
    cam = load_camera_model()
    from weld_perception.camera_model import config_dir
    base = [[0.18, 0.08, 0.0], [0.32, 0.08, 0.0], [0.32, -0.09, 0.0], [0.18, -0.09, 0.0],
            [0.25, 0.0, 0.0]]
    px = cam.project(np.array(base))
    refs = tmp_path / 'refs.yaml'
    refs.write_text('points:\n' + ''.join(f'  - {{pixel: [{u}, {v}], base: {b}}}\n'
                                         for (u, v), b in zip(px.tolist(), base)))
    out_file = tmp_path / 'calibration.yaml'
    code, out, _ = run(capsys, 'calibrate', 'plate', '--camera-info',
                       str(config_dir() / 'camera_info.yaml'), '--points', str(refs),
                       '--out', str(out_file))
    assert code == 0 and json.loads(out)['rms_px'] < 1e-3
    code, out, _ = run(capsys, 'detect', str(tmp_path / 'nothing.png'), '--calibration',
                       str(out_file))
    assert code == 1


def test_help_and_console_script():
    proc = subprocess.run([sys.executable, '-m', 'weld_perception.seam_cli', '--help'],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and 'weld-seam detect IMAGE' in proc.stdout
