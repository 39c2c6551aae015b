"""Rendered crawls: the robot moves between the first and the last frame, and only the robot.

The 3D view runs through the command line in a child process: MuJoCo fixes its GL platform
when first imported, and this test process may have imported it already for other tests.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import worm_sim
from worm_sim.cli import main
from worm_sim.render import gl, render_crawl
from worm_sim.render.video import write_mp4

FRAMES = 10
FPS = 10.0                 # 10 frames span 0.9 s of the first stroke
WIDTH, HEIGHT = 320, 180
#: a channel changing by more than this is a changed pixel (the GIF's palette steps are smaller)
CHANGED = 24
#: pixels of slack around the robot's box (antialiased edges)
SLACK_PX = 3
ROOT = Path(__file__).resolve().parents[2]


def assert_only_the_robot_moved(first, last, boxes, caption_box):
    """Pixels that differ between ``first`` and ``last`` (H x W x 3) below the caption band lie
    in the robot's box of the first or the last frame, and there are plenty of them; the robot's
    box moved forward (to the right)."""
    changed = (np.abs(first.astype(int) - last.astype(int)) > CHANGED).any(axis=2)
    changed[:caption_box[3]] = False
    rows, cols = np.nonzero(changed)
    inside = np.zeros(rows.shape, bool)
    for left, top, right, bottom in (boxes[0], boxes[-1]):
        inside |= ((cols >= left - SLACK_PX) & (cols <= right + SLACK_PX)
                   & (rows >= top - SLACK_PX) & (rows <= bottom + SLACK_PX))
    assert rows.size > 100, f'only {rows.size} pixels changed: the robot did not move'
    assert inside.mean() > 0.99, f'{(~inside).sum()} of {rows.size} changed pixels are off the robot'
    assert boxes[-1][2] - boxes[0][2] > 2.0, 'the front did not move forward in the picture'
    assert boxes[-1][0] >= boxes[0][0] - 1.0, 'the rear moved back in the picture'


def fake_ffmpeg(folder: Path) -> Path:
    """An ``ffmpeg`` that stores the raw frames it is piped as its output file."""
    script = folder / 'ffmpeg'
    script.write_text(f'#!{sys.executable}\nimport sys, shutil\n'
                      'shutil.copyfileobj(sys.stdin.buffer, open(sys.argv[-1], "wb"))\n')
    script.chmod(0o755)
    return script


def test_mujoco_render_of_ten_frames_moves_the_robot_and_only_it(tmp_path):
    out = tmp_path / 'crawl.gif'
    env = {**os.environ, 'PYTHONPATH': str(ROOT),
           'PATH': f'{fake_ffmpeg(tmp_path).parent}{os.pathsep}{os.environ["PATH"]}'}
    env.pop('MUJOCO_GL', None)                     # the command picks EGL or OSMesa itself
    done = subprocess.run(
        [sys.executable, '-m', 'worm_sim', 'render', '--scene', 'flat3d', '--frames',
         str(FRAMES), '--fps', str(FPS), '--width', str(WIDTH), '--height', str(HEIGHT),
         '--out', str(out), '--json'], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result['view'] == '3d' and result['tier'] == 'L3'
    assert result['gl_backend'] in gl.BACKENDS
    assert result['frames'] == FRAMES
    with Image.open(out) as gif:
        assert gif.n_frames == FRAMES and gif.size == (WIDTH, HEIGHT)
        gif.seek(0)
        first = np.asarray(gif.convert('RGB'))
        gif.seek(FRAMES - 1)
        last = np.asarray(gif.convert('RGB'))
    assert_only_the_robot_moved(first, last, result['robot_boxes_px'], result['caption_box_px'])
    # an encoder on PATH: the MP4 beside the GIF holds every frame (here, raw)
    mp4 = out.with_suffix('.mp4')
    assert str(mp4) in result['written']
    assert mp4.stat().st_size == FRAMES * WIDTH * HEIGHT * 3


@pytest.mark.parametrize('tier', ['L0', 'L1', 'L2', 'L3'])
def test_side_view_of_any_tier_moves_the_robot_and_only_it(tier):
    scene = worm_sim.load_scene('flat3d' if tier == 'L3' else 'flat')
    rendering = render_crawl(scene, tier, 1, WIDTH, HEIGHT, FPS, max_frames=FRAMES, view='2d')
    assert len(rendering.frames) == FRAMES and rendering.view == '2d'
    assert rendering.frames[0].shape == (HEIGHT, WIDTH, 3)
    assert rendering.times_s[-1] == pytest.approx((FRAMES - 1) / FPS, abs=0.011)
    assert_only_the_robot_moved(rendering.frames[0], rendering.frames[-1],
                                rendering.robot_boxes_px, rendering.caption_box_px)
    # the caption (time, pressure) changed too
    band = slice(0, rendering.caption_box_px[3])
    assert (rendering.frames[0][band] != rendering.frames[-1][band]).any()


@pytest.mark.parametrize('args, named', [
    (['--width', '10'], '--width'),
    (['--fps', '0'], '--fps'),
    (['--frames', '0'], '--frames'),
    (['--cycles', 'two'], '--cycles'),
    (['--view', 'top'], '--view'),
    (['--scene', 'flat', '--tier', 'L2', '--view', '3d'], '--view'),
    (['--scene', 'flat', '--tier', 'L3'], '--tier'),
])
def test_bad_arguments_are_refused_by_name_with_status_2(tmp_path, capsys, args, named):
    assert main(['render', *args, '--out', str(tmp_path / 'crawl.gif')]) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / 'crawl.gif').exists()


@pytest.mark.parametrize('out, why', [('crawl.avi', '.gif, .mp4 or .png'),
                                      ('missing/crawl.gif', 'does not exist')])
def test_a_bad_output_path_is_refused_by_name(tmp_path, capsys, out, why):
    assert main(['render', '--scene', 'flat', '--out', str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert '--out' in err and why in err


def test_mp4_without_an_encoder_is_refused_and_a_gif_gets_a_note(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('PATH', str(tmp_path))      # no ffmpeg
    monkeypatch.setitem(sys.modules, 'imageio_ffmpeg', None)
    assert main(['render', '--scene', 'flat', '--out', str(tmp_path / 'crawl.mp4')]) == 2
    assert '--out' in capsys.readouterr().err
    assert main(['render', '--scene', 'flat', '--frames', '3', '--width', '96', '--height', '64',
                 '--out', str(tmp_path / 'crawl.gif')]) == 0
    assert 'no MP4 encoder' in capsys.readouterr().out
    assert (tmp_path / 'crawl.gif').exists() and not (tmp_path / 'crawl.mp4').exists()


def test_mp4_needs_even_sizes(tmp_path):
    frames = [np.zeros((63, 96, 3), np.uint8)]
    with pytest.raises(ValueError, match='--width/--height'):
        write_mp4(frames, tmp_path / 'x.mp4', 10.0, str(fake_ffmpeg(tmp_path)))


def test_an_on_screen_gl_backend_is_refused_by_name(monkeypatch):
    monkeypatch.setenv('MUJOCO_GL', 'glfw')
    monkeypatch.delitem(sys.modules, 'mujoco', raising=False)
    with pytest.raises(gl.GLUnavailableError, match='MUJOCO_GL=glfw'):
        gl.select_backend()
