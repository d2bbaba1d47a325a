"""Synthetic drones: exact geometry, LabelImg files, determinism, sequences, config and CLI."""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from dsops.core.errors import UsageError
from dsops.synth import CLASS_WIDTHS, PROFILES, Pose, SequenceConfig, SynthConfig, read_truth, render_dataset
from dsops.synth.dataset import render_clip, render_image
from dsops.synth.drones import fixed_model, generic_model
from dsops.synth.render import Projection, composite, project

CAM = PROFILES["synth-vga"]


@pytest.mark.parametrize("cls", ["drone1", "drone2", "drone3"])
@pytest.mark.parametrize("elev", [-5.0, 0.0, 30.0])
def test_fixed_pose_width_is_similar_triangle(cls, elev):
    model = fixed_model(cls)
    for Z in (1.5, 7.0, 40.0):
        proj = project(model, Pose(0.0, 0.0, elev), CAM, (0.3, -0.2, Z))
        x1, _, x2, _ = proj.box
        expected = CLASS_WIDTHS[cls] * CAM.focal_mm / (Z * CAM.pixel_um * 1e-3)
        assert x2 - x1 == pytest.approx(expected, rel=1e-9)
        # D = W f / (p s) recovers the depth
        assert CLASS_WIDTHS[cls] * CAM.focal_px / (x2 - x1) == pytest.approx(Z, rel=1e-9)


def test_yaw_changes_width_and_truth_records_it():
    model = fixed_model("drone3")
    w0 = np.diff(project(model, Pose(0, 0, 10), CAM, (0, 0, 10)).box[::2])[0]
    w1 = np.diff(project(model, Pose(33, 8, 10), CAM, (0, 0, 10)).box[::2])[0]
    assert abs(w1 - w0) > 0.01 * w0
    cfg = SynthConfig(num_images=4, pose="random", background_fraction=0, seed=5)
    _, objs, _ = render_image(cfg, 0)
    for o in objs:
        assert o.projected_width_px == pytest.approx(o.box.width)


def test_generic_width_varies_and_is_recorded():
    rng = np.random.default_rng(0)
    widths = {round(generic_model(rng).width_m, 4) for _ in range(8)}
    assert len(widths) == 8 and all(0.3 <= w <= 1.0 for w in widths)


def test_rendered_extent_matches_box_subpixel():
    """Paint the projected model white on black: coverage starts in the pixel holding x1 and ends in the pixel
    holding x2 (no spill beyond, none missing), so the truth box is the rendered object's tight extent."""
    for cls, Z in (("drone1", 9.3), ("drone2", 2.1), ("drone3", 17.0)):
        p = project(fixed_model(cls), Pose(0, 0, 20), CAM, (0.11, 0.07, Z))
        white = Projection(p.polygons, tuple((1.0, 1.0, 1.0) for _ in p.colors), tuple(1.0 for _ in p.alphas), p.box)
        img = np.zeros((CAM.height, CAM.width, 3), np.float32)
        composite(img, white)
        cov = img[..., 0]
        cols = np.nonzero(cov.max(0) > 0.03)[0]
        rows = np.nonzero(cov.max(1) > 0.03)[0]
        x1, y1, x2, y2 = p.box
        assert cols[0] == pytest.approx(x1, abs=1.0) and cols[-1] + 1 == pytest.approx(x2, abs=1.0)
        assert rows[0] == pytest.approx(y1, abs=1.0) and rows[-1] + 1 == pytest.approx(y2, abs=1.0)
        # nothing is painted outside the pixels the box touches
        assert cov[:, : int(np.floor(x1))].max() == 0 and cov[:, int(np.ceil(x2)):].max() == 0
        assert cov[: int(np.floor(y1))].max() == 0 and cov[int(np.ceil(y2)):].max() == 0


def test_render_image_is_deterministic_and_seed_dependent():
    cfg = SynthConfig(num_images=3, seed=11)
    a, oa, _ = render_image(cfg, 2)
    b, ob, _ = render_image(cfg, 2)
    assert np.array_equal(a, b) and oa == ob
    c, _, _ = render_image(replace(cfg, seed=12), 2)
    assert not np.array_equal(a, c)


def test_overlap_fraction_places_pairs_that_partly_hide_each_other():
    from dsops.core.geometry import box_iou, box_overlap
    from dsops.synth.dataset import OVERLAP_RANGE

    plain = SynthConfig(seed=4, max_objects=3, background_fraction=0.0)
    crowd = replace(plain, overlap_fraction=1.0)

    def scenes(cfg):
        for i in range(30):
            _, objs, _ = render_image(cfg, i)
            b = [o.box.xyxy for o in objs]
            yield objs, [(j, k) for j in range(len(b)) for k in range(j + 1, len(b))], b

    for objs, pairs, b in scenes(plain):
        assert all(box_iou([b[j]], [b[k]])[0, 0] <= 0.05 for j, k in pairs)
    crowded = 0
    for objs, pairs, b in scenes(crowd):
        assert [o.distance_m for o in objs] == sorted((o.distance_m for o in objs), reverse=True)  # far to near
        ov = [box_overlap([b[j]], [b[k]])[0, 0] for j, k in pairs]
        hit = [v for v in ov if v > 0.05]
        # overlapping pairs cover OVERLAP_RANGE of the smaller box, never more, so the hidden one keeps a visible
        # part; most images with two or more drones hold such a pair (a drone not placed in 20 tries is dropped)
        assert all(OVERLAP_RANGE[0] - 1e-9 <= v <= OVERLAP_RANGE[1] + 1e-9 for v in hit), ov
        crowded += len(objs) >= 2 and len(hit) >= 1
    assert crowded >= 15
    with pytest.raises(UsageError, match="overlap_fraction"):
        SynthConfig(overlap_fraction=1.5)


def test_skyline_is_where_a_horizon_changes_from_sky_to_ground():
    from dsops.synth.background import background_and_skyline

    for seed in range(5):
        img, skyline = background_and_skyline(np.random.default_rng(seed), 240, 320, "horizon")
        assert skyline.shape == (320,)
        # the sky's lower edge is the strongest vertical step of a column: on the skyline, not a pixel off it
        step = np.abs(np.diff(img.mean(axis=2), axis=0))
        off = step.argmax(axis=0) + 0.5 - skyline
        assert abs(np.median(off)) <= 0.5 and np.mean(np.abs(off) <= 3) > 0.8, (seed, np.percentile(off, [5, 50, 95]))
        assert background_and_skyline(np.random.default_rng(seed), 240, 320, "sky")[1] is None


def test_skyline_fraction_puts_drones_of_horizon_frames_across_the_skyline():
    from dsops.synth.background import background_and_skyline

    plain = SynthConfig(seed=5, backgrounds=("horizon",), background_fraction=0.0, max_objects=2)
    across = replace(plain, skyline_fraction=1.0)

    def offsets(cfg):
        """Each drone's box centre row minus the skyline's row under it, in box heights."""
        out = []
        for i in range(30):
            rng = np.random.default_rng([cfg.seed, 0, i])
            rng.integers(1)   # render_image's draw of the background kind, then the same background draws
            _, skyline = background_and_skyline(rng, CAM.height, CAM.width, "horizon")
            for o in render_image(cfg, i)[1]:
                b = o.box
                out.append(((b.y1 + b.y2) / 2 - skyline[int((b.x1 + b.x2) / 2)]) / (b.y2 - b.y1))
        return np.array(out)

    assert np.all(np.abs(offsets(across)) <= 0.25 + 1e-6)
    assert np.mean(np.abs(offsets(plain)) > 1) > 0.5   # placed anywhere, most drones are off the skyline
    # the option draws from the generator only in horizon frames: the others render as they did without it
    skies = replace(plain, backgrounds=("sky", "clouds"))
    for i in range(3):
        assert np.array_equal(render_image(skies, i)[0], render_image(replace(skies, skyline_fraction=1.0), i)[0])
    with pytest.raises(UsageError, match="skyline_fraction"):
        SynthConfig(skyline_fraction=-0.1)


def test_workers_do_not_change_bytes(tmp_path):
    cfg = SynthConfig(num_images=6, camera=CAM.with_size(160, 120), seed=3)
    render_dataset(tmp_path / "a", cfg, workers=1, progress=False)
    render_dataset(tmp_path / "b", cfg, workers=2, progress=False)
    for sub in ("images", "labels"):
        for f in sorted((tmp_path / "a" / sub).iterdir()):
            assert f.read_bytes() == (tmp_path / "b" / sub / f.name).read_bytes(), f.name
    assert json.loads((tmp_path / "a/truth.json").read_text())["images"] == \
        json.loads((tmp_path / "b/truth.json").read_text())["images"]


def test_labelimg_files_match_truth(synth_dataset):
    truth = read_truth(synth_dataset)
    classes = truth["classes"]
    assert (synth_dataset / "labels/classes.txt").read_text().split() == classes
    empty = 0
    for rec in truth["images"]:
        stem = rec["image"].split("/")[-1][:-4]
        assert (synth_dataset / rec["image"]).is_file()
        root = ET.parse(synth_dataset / "annotations" / f"{stem}.xml").getroot()
        assert root.tag == "annotation" and root.findtext("filename") == f"{stem}.jpg"
        assert (int(root.findtext("size/width")), int(root.findtext("size/height"))) == (320, 240)
        objs = root.findall("object")
        assert len(objs) == len(rec["objects"])
        for o, t in zip(objs, rec["objects"]):
            assert o.findtext("name") == t["cls"]
            bb = [int(o.findtext(f"bndbox/{k}")) for k in ("xmin", "ymin", "xmax", "ymax")]
            x1, y1, x2, y2 = t["xyxy"]
            near = [int(math.floor(v + 0.5)) for v in (max(x1, 1), max(y1, 1), x2, y2)]
            assert bb == near
        lines = (synth_dataset / "labels" / f"{stem}.txt").read_text().splitlines()
        assert len(lines) == len(rec["objects"])
        for line, t in zip(lines, rec["objects"]):
            c, cx, cy, w, h = line.split()
            x1, y1, x2, y2 = t["xyxy"]
            assert int(c) == t["cls_id"] == classes.index(t["cls"])
            assert float(cx) == pytest.approx((x1 + x2) / 640, abs=1e-6)
            assert float(w) == pytest.approx((x2 - x1) / 320, abs=1e-6)
            assert 0 <= x1 < x2 <= 320 and 0 <= y1 < y2 <= 240
        empty += not rec["objects"]
    assert empty >= 1
    assert {o["cls"] for r in truth["images"] for o in r["objects"]} == set(classes)


def test_axial_sequence_flies_along_the_optical_axis(tmp_path):
    cam = PROFILES["synth"].with_size(480, 270)
    seq = SequenceConfig(clips=1, frames=12, fps=10.0, trajectory="axial", d0=8.0, d1=30.0, cls="drone1")
    cfg = SynthConfig(camera=cam, classes=("drone1",), pose="fixed", elevation_deg=(10.0, 10.0), sequence=seq,
                      seed=2)
    frames = list(render_clip(cfg, 0))
    depths = [objs[0].distance_m for _, _, _, objs, _ in frames]
    assert depths == pytest.approx(list(np.linspace(8.0, 30.0, 12)))
    assert [t for _, t, _, _, _ in frames] == pytest.approx([f / 10.0 for f in range(12)])
    for _, _, _, objs, _ in frames:
        o = objs[0]
        assert o.box.width == pytest.approx(0.62 * cam.focal_px / o.distance_m, rel=1e-9)
    render_dataset(tmp_path, replace(cfg, sequence=replace(seq, clips=2, frames=3, first_clip=11)), progress=False)
    names = sorted(p.name for p in (tmp_path / "images").iterdir())
    assert names == [f"clip{c}_{f:06d}.jpg" for c in (11, 12) for f in range(3)]
    truth = read_truth(tmp_path)
    assert [r["clip"] for r in truth["images"]] == ["clip11"] * 3 + ["clip12"] * 3
    from dsops.optics.camera import get_camera
    assert get_camera(tmp_path / "camera.yaml") == cam


@pytest.mark.parametrize("traj", ["lateral", "random"])
def test_other_trajectories_stay_in_view(traj):
    seq = SequenceConfig(clips=1, frames=40, trajectory=traj, d0=3.0, d1=12.0, cls="drone2")
    cfg = SynthConfig(classes=("drone2",), sequence=seq, seed=1, noise_max=0)
    frames = list(render_clip(cfg, 0))
    assert all(len(objs) == 1 for *_, objs, _ in frames)
    cx = [(o[0].box.x1 + o[0].box.x2) / 2 for *_, o, _ in frames]
    assert max(cx) - min(cx) > 50  # it really moves
    steps = np.abs(np.diff(cx))
    assert steps.max() < 40  # smoothly


def test_config_round_trip_and_schema_errors(tmp_path):
    cfg = SynthConfig(num_images=5, classes=("drone2", "drone"), distance={"drone2": (1.0, 4.0)}, seed=9,
                      sequence=SequenceConfig(trajectory="lateral"))
    assert SynthConfig.from_dict(cfg.to_dict()) == cfg
    assert SynthConfig.from_dict({"camera": "synth", "image_size": [800, 600]}).camera.width == 800
    with pytest.raises(UsageError, match="did you mean 'num_images'"):
        SynthConfig.from_dict({"num_image": 3})
    with pytest.raises(UsageError, match="classes"):
        SynthConfig.from_dict({"classes": ["drone9"]})
    bad = tmp_path / "synth.yaml"
    bad.write_text("num_images: 3\npose: tilted\n")
    from dsops.core.schema import load_config
    with pytest.raises(UsageError) as e:
        SynthConfig.from_dict(load_config(bad, "synth"), file=bad)
    assert "synth.yaml:2" in str(e.value)


def test_cli_synth(tmp_path, capsys):
    from dsops.cli import main

    rc = main(["synth", str(tmp_path / "out"), "-n", "3", "--imgsz", "160x120", "--classes", "drone1,drone3",
               "--formats", "yolo", "--seed", "4", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["images"] == 3 and set(doc["per_class"]) == {"drone1", "drone3"}
    assert not (tmp_path / "out/annotations").exists()
    assert (tmp_path / "out/labels/classes.txt").read_text() == "drone1\ndrone3\n"
    import cv2

    sheet = cv2.imread(doc["preview"])
    assert sheet is not None and sheet.shape[1] == 4 * 400  # 3 tiles + 1 blank in one row
    assert main(["synth", str(tmp_path / "x"), "--imgsz", "big"]) == 2
    assert main(["synth", str(tmp_path / "x"), "--distance", "drone2=far"]) == 2
    capsys.readouterr()
    assert main(["synth", str(tmp_path / "d"), "-n", "4", "--imgsz", "160x120", "--classes", "drone2",
                 "--distance", "drone2=2:3", "--background-fraction", "0", "--preview", "0", "--json"]) == 0
    truth = read_truth(tmp_path / "d")
    assert all(2 <= o["distance_m"] <= 3 for r in truth["images"] for o in r["objects"])


def test_subpixel_shift_moves_the_rendered_drone_by_the_same_amount():
    """Antialiasing keeps sub-pixel truth: shifting the projection by 0.3 px moves the coverage centroid 0.3 px."""
    p = project(fixed_model("drone1"), Pose(0, 0, 20), CAM, (0.0, 0.0, 25.0))  # ~34 px wide
    cents = []
    for du in (0.0, 0.3):
        q = p.shifted(du, 0.0)
        white = Projection(q.polygons, tuple((1.0, 1.0, 1.0) for _ in q.colors), tuple(1.0 for _ in q.alphas), q.box)
        img = np.zeros((CAM.height, CAM.width, 3), np.float32)
        composite(img, white)
        cov = img[..., 0]
        xs = np.arange(CAM.width) + 0.5
        cents.append(float((cov.sum(0) * xs).sum() / cov.sum()))
    assert cents[1] - cents[0] == pytest.approx(0.3, abs=0.03)
