"""Cornell reader: crafted bad/odd files with hand-computed answers, plus the real sample."""

from __future__ import annotations

import pickle
import time

import cv2
import numpy as np
import pytest
import tifffile

from toolkit.cornell import (
    CornellCloud,
    CornellDataset,
    ObjectInfo,
    format_pcd_ascii,
    normalise_image_id,
    parse_background_mapping,
    parse_pcd_ascii,
    parse_rects,
    parse_z_txt,
    read_depth,
    read_pcd_header,
    read_rects,
    read_rgb,
)
from toolkit.cornell.validate import inspect_dataset
from toolkit.errors import InputFileError, UserError

RECT_A = [(253.0, 319.7), (309.0, 324.0), (307.0, 350.0), (251.0, 345.7)]
RECT_B = [(10.0, 20.0), (30.0, 20.0), (30.0, 25.0), (10.0, 25.0)]


def rect_text(*rects, eol="\n", trail=""):
    return "".join(f"{x:g} {y:g}{trail}{eol}" for r in rects for x, y in r)


# --------------------------------------------------------------------------------------------
# cpos / cneg


def test_parse_rects_crlf_trailing_spaces_blank_lines():
    text = "\r\n" + rect_text(RECT_A, eol="\r\n", trail=" ") + "\r\n   \r\n" + rect_text(RECT_B, eol="\r\n")
    r = parse_rects(text)
    assert r.corners.shape == (2, 4, 2)
    assert r.corners.dtype == np.float64
    np.testing.assert_array_equal(r.corners[0], RECT_A)
    np.testing.assert_array_equal(r.corners[1], RECT_B)
    assert r.dropped_nan == 0 and not r.empty


def test_parse_rects_no_final_newline_and_tabs():
    text = rect_text(RECT_B).replace(" ", "\t").rstrip("\n")
    np.testing.assert_array_equal(parse_rects(text).corners[0], RECT_B)


@pytest.mark.parametrize("text", ["", "\r\n", "  \n\n \r\n"])
def test_parse_rects_empty_file_is_zero_rects(text):
    r = parse_rects(text)
    assert r.corners.shape == (0, 4, 2) and r.empty and r.dropped_nan == 0


@pytest.mark.parametrize("nan", ["NaN", "nan", "NAN"])
def test_parse_rects_nan_rect_dropped_and_counted(nan):
    bad = f"1 2\n3 {nan}\n5 6\n7 8\n"
    r = parse_rects(rect_text(RECT_A) + bad + rect_text(RECT_B) + f"{nan} {nan}\n" * 4)
    assert r.dropped_nan == 2
    np.testing.assert_array_equal(r.corners, [RECT_A, RECT_B])
    assert not r.empty


def test_parse_rects_only_nan_is_not_empty():
    r = parse_rects("nan nan\n" * 4)
    assert len(r) == 0 and r.dropped_nan == 1 and not r.empty


def test_read_rects_seven_lines_names_file_and_line(tmp_path):
    p = tmp_path / "pcd0100cpos.txt"
    p.write_text(rect_text(RECT_A) + "1 2\n\n3 4\n5 6\n")  # 7 coordinate lines, last on line 8
    with pytest.raises(InputFileError) as ei:
        read_rects(p)
    assert ei.value.path == str(p) and ei.value.line == 8
    assert "pcd0100cpos.txt:8" in str(ei.value) and "multiple of 4" in str(ei.value)


def test_read_rects_non_number_names_line(tmp_path):
    p = tmp_path / "pcd0101cneg.txt"
    p.write_bytes(b"1 2\r\n3 4\r\n5 x6\r\n7 8\r\n")
    with pytest.raises(InputFileError) as ei:
        read_rects(p)
    assert ei.value.line == 3 and "x6" in ei.value.reason and str(p) in str(ei.value)


@pytest.mark.parametrize("line", ["1 2 3", "17"])
def test_parse_rects_wrong_field_count(line):
    with pytest.raises(InputFileError) as ei:
        parse_rects(f"1 2\n{line}\n3 4\n5 6\n", source="f.txt")
    assert ei.value.line == 2 and ei.value.path == "f.txt"


def test_read_rects_utf8_bom(tmp_path):
    (tmp_path / "b.txt").write_bytes(b"\xef\xbb\xbf" + rect_text(RECT_B).encode())
    np.testing.assert_array_equal(read_rects(tmp_path / "b.txt").corners[0], RECT_B)


def test_read_rects_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="cannot read"):
        read_rects(tmp_path / "nope.txt")


def test_corners_are_read_only():
    r = parse_rects(rect_text(RECT_A))
    with pytest.raises(ValueError):
        r.corners[0, 0, 0] = 1.0


# --------------------------------------------------------------------------------------------
# images and depth


def test_read_rgb_channel_order(tmp_path):
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 0] = 200  # blue in OpenCV order
    cv2.imwrite(str(tmp_path / "a.png"), bgr)
    rgb = read_rgb(tmp_path / "a.png")
    assert rgb.shape == (4, 5, 3) and rgb.dtype == np.uint8
    assert (rgb[..., 2] == 200).all() and (rgb[..., 0] == 0).all()


def test_read_rgb_undecodable(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(InputFileError, match="not a decodable image"):
        read_rgb(tmp_path / "bad.png")
    with pytest.raises(InputFileError):
        read_rgb(tmp_path / "missing.png")


def test_read_depth(tmp_path):
    d = np.arange(12, dtype=np.float64).reshape(3, 4) / 10
    tifffile.imwrite(tmp_path / "d.tiff", d)
    out = read_depth(tmp_path / "d.tiff")
    assert out.dtype == np.float32 and out.shape == (3, 4)
    np.testing.assert_allclose(out, d, rtol=1e-6)


def test_read_depth_errors(tmp_path):
    tifffile.imwrite(tmp_path / "rgb.tiff", np.zeros((3, 4, 3), np.uint8))
    with pytest.raises(InputFileError, match="2D"):
        read_depth(tmp_path / "rgb.tiff")
    (tmp_path / "junk.tiff").write_bytes(b"II*\x00garbage")
    with pytest.raises(InputFileError, match="TIFF"):
        read_depth(tmp_path / "junk.tiff")
    with pytest.raises(InputFileError):
        read_depth(tmp_path / "missing.tiff")


# --------------------------------------------------------------------------------------------
# point clouds

# The header of a real Cornell cloud (pcd0100.txt): no VERSION line, rgb 0.
REAL_STYLE = """# .PCD v.7 - Point Cloud Data file format
FIELDS x y z rgb index
SIZE 4 4 4 4 4
TYPE F F F F U
COUNT 1 1 1 1 1
WIDTH 3
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS 3
DATA ascii
1924.064 -647.111 -119.4176 0 25547
1924.412 -649.678 -119.7147 0 25548
3 4 0 0 641
"""


def test_parse_real_style_cloud_and_pixels():
    c = parse_pcd_ascii(REAL_STYLE)
    assert c.points_mm.dtype == np.float32 and c.points_mm.shape == (3, 3)
    assert c.index.dtype == np.int64 and c.index.tolist() == [25547, 25548, 641]
    assert (c.rgb == 0).all() and c.rgb.dtype == np.uint8
    rows, cols = c.pixels_rc()
    assert rows.tolist() == [39, 39, 1] and cols.tolist() == [587, 588, 1]  # 25547 = 39*640 + 587
    org = c.organized()
    assert org.shape == (480, 640, 3) and org.dtype == np.float32
    np.testing.assert_allclose(org[39, 587], [1924.064, -647.111, -119.4176], rtol=1e-6)
    assert np.isnan(org[0, 0]).all()
    assert np.isfinite(org).all(axis=2).sum() == 3
    rng_m = c.range_image_m()
    assert rng_m.shape == (480, 640) and rng_m.dtype == np.float32
    assert rng_m[1, 1] == pytest.approx(0.005)  # |(3, 4, 0)| mm = 5 mm
    assert np.isnan(rng_m).sum() == 480 * 640 - 3


def test_pcd_round_trip_exact_rgb_and_index():
    rng = np.random.default_rng(3)
    n = 500
    pts = (rng.normal(size=(n, 3)) * 800).astype(np.float32)
    rgb = rng.integers(0, 256, size=(n, 3)).astype(np.uint8)
    rgb[:3] = [[255, 255, 255], [0, 0, 0], [1, 2, 3]]
    idx = rng.choice(480 * 640, size=n, replace=False)
    text = format_pcd_ascii(pts, rgb, idx)
    c = parse_pcd_ascii(text)
    np.testing.assert_allclose(c.points_mm, pts, atol=5e-4)
    np.testing.assert_array_equal(c.rgb, rgb)
    np.testing.assert_array_equal(c.index, idx)
    assert parse_pcd_ascii(text.encode("ascii")).index.tolist() == idx.tolist()
    # index -> pixel agreement: each point sits at (index // 640, index % 640)
    org = c.organized()
    np.testing.assert_array_equal(org[idx // 640, idx % 640], c.points_mm)
    np.testing.assert_array_equal(c.organized_rgb()[idx // 640, idx % 640], rgb)


def test_format_pcd_is_deterministic_and_header():
    pts = np.array([[1.0, 2.0, 3.0], [-0.5, 0.25, 1000.0]], np.float32)
    a = format_pcd_ascii(pts, np.array([[1, 2, 3], [4, 5, 6]], np.uint8), [5, 7])
    b = format_pcd_ascii(pts.copy(), np.array([[1, 2, 3], [4, 5, 6]], np.uint8), np.array([5, 7]))
    assert a == b
    lines = a.splitlines()
    assert "FIELDS x y z rgb index" in lines and "POINTS 2" in lines and lines[10] == "DATA ascii"
    assert lines[11].startswith("1.000 2.000 3.000 ") and lines[11].endswith(" 5")
    assert lines[12].startswith("-0.500 0.250 1000.000 ")
    assert len(parse_pcd_ascii(format_pcd_ascii(np.zeros((0, 3))))) == 0


def test_pcd_rgb_integer_conventions():
    base = REAL_STYLE.replace("POINTS 3", "POINTS 2").replace("WIDTH 3", "WIDTH 2")
    body_int = "1 1 1 4210752 0\n2 2 2 16711680 1\n"  # 0x404040 grey, 0xff0000 red
    head = base.split("DATA ascii\n")[0] + "DATA ascii\n"
    c = parse_pcd_ascii(head + body_int)  # TYPE F but integer-valued floats
    assert c.rgb.tolist() == [[64, 64, 64], [255, 0, 0]]
    c = parse_pcd_ascii(head.replace("TYPE F F F F U", "TYPE F F F U U") + body_int)
    assert c.rgb.tolist() == [[64, 64, 64], [255, 0, 0]]


def test_pcd_nan_rows_dropped_and_field_order():
    text = ("VERSION 0.7\nFIELDS index x y z rgb\nTYPE U F F F F\nPOINTS 3\nDATA ascii\n"
            "7 1 2 3 0\n8 nan nan nan 0\n9 4 5 6 0\n")
    c = parse_pcd_ascii(text)
    assert c.index.tolist() == [7, 9]
    np.testing.assert_array_equal(c.points_mm, [[1, 2, 3], [4, 5, 6]])


def test_pcd_truncated(tmp_path):
    full = format_pcd_ascii(np.ones((10, 3), np.float32))
    cut = full[: full.rindex("\n", 0, len(full) - 1) + 1]  # last row removed
    with pytest.raises(InputFileError, match="truncated: POINTS 10 but 9"):
        parse_pcd_ascii(cut, source="c.txt")
    with pytest.raises(InputFileError) as ei:  # cut mid-row
        parse_pcd_ascii(full[:-4], source="c.txt")
    assert ei.value.line == 21  # 11 header lines, the 10th row is line 21


def test_pcd_bad_rows_and_headers():
    head = "FIELDS x y z rgb index\nPOINTS 2\nDATA ascii\n"
    with pytest.raises(InputFileError) as ei:
        parse_pcd_ascii(head + "1 2 3 0 0\n1 2 zz 0 1\n")
    assert ei.value.line == 5 and "zz" in ei.value.reason
    with pytest.raises(InputFileError, match="extra"):
        parse_pcd_ascii(head + "1 2 3 0 0\n1 2 3 0 1\n1 2 3 0 2\n")
    with pytest.raises(InputFileError, match="no DATA"):
        parse_pcd_ascii("FIELDS x y z rgb index\nPOINTS 2\n")
    with pytest.raises(InputFileError, match="binary"):
        parse_pcd_ascii(head.replace("ascii", "binary") + "\x00\x01")
    with pytest.raises(InputFileError, match="lacks index"):
        parse_pcd_ascii("FIELDS x y z\nPOINTS 0\nDATA ascii\n")
    with pytest.raises(InputFileError, match="unknown keyword") as ei:
        parse_pcd_ascii("FIELDS x y z rgb index\nBOGUS 1\nPOINTS 0\nDATA ascii\n")
    assert ei.value.line == 2
    with pytest.raises(InputFileError, match="integers"):
        parse_pcd_ascii("FIELDS x y z rgb index\nPOINTS many\nDATA ascii\n")


def test_read_pcd_header_checks_only_header(tmp_path):
    p = tmp_path / "pcd0100.txt"
    p.write_text(REAL_STYLE)
    h = read_pcd_header(p)
    assert h.points == 3 and h.fields == ("x", "y", "z", "rgb", "index") and h.n_lines == 10
    p.write_text("garbage\n")
    with pytest.raises(InputFileError, match="unknown keyword"):
        read_pcd_header(p)


def test_pcd_parse_speed_100k_points():
    rng = np.random.default_rng(0)
    n = 100_000
    text = format_pcd_ascii(rng.normal(size=(n, 3)) * 500, None, rng.choice(480 * 640, n, replace=False))
    t0 = time.perf_counter()
    c = parse_pcd_ascii(text)
    elapsed = time.perf_counter() - t0
    assert len(c) == n
    assert elapsed < 1.0, f"parsing 100k points took {elapsed:.2f} s"


def test_cloud_shape_checks():
    with pytest.raises(ValueError):
        CornellCloud(np.zeros((2, 3)), np.zeros((1, 3)), np.zeros(2))


# --------------------------------------------------------------------------------------------
# z.txt and backgrounds


def test_parse_z_txt_ids_duplicates_and_conflicts():
    text = ("100 1 mouse C:\\data\\pcd0100r.png\r\n"
            "\r\n"
            "pcd0101 1 mouse path\r\n"
            "100 1 mouse C:\\data\\pcd0100r.png\r\n"  # identical repeat: fine
            "0102 2 banana x\n"
            "102 3 apple x\n")  # contradiction: first kept
    warnings: list[str] = []
    z = parse_z_txt(text, "z.txt", warnings)
    assert z == {"pcd0100": ObjectInfo(1, "mouse"), "pcd0101": ObjectInfo(1, "mouse"),
                 "pcd0102": ObjectInfo(2, "banana")}
    assert len(warnings) == 1 and "z.txt:6" in warnings[0] and "pcd0102" in warnings[0]


def test_parse_z_txt_bad_lines():
    with pytest.raises(InputFileError) as ei:
        parse_z_txt("100 1 mouse\n101 1\n", "z.txt")
    assert ei.value.line == 2
    with pytest.raises(InputFileError) as ei:
        parse_z_txt("100 one mouse\n", "z.txt")
    assert ei.value.line == 1
    problems: list = []
    assert parse_z_txt("100 one mouse\n101 4 cup\n", "z.txt", problems=problems) == {
        "pcd0101": ObjectInfo(4, "cup")}
    assert len(problems) == 1 and problems[0].line == 1


def test_parse_background_mapping_styles():
    text = "pcd0100r.png pcdb0002r.png\r\npcd0101 pcdb_0003.png\n\n0102 7\npcd0100r.png pcdb0009r.png\n"
    assert parse_background_mapping(text) == {"pcd0100": 2, "pcd0101": 3, "pcd0102": 7}
    with pytest.raises(InputFileError) as ei:
        parse_background_mapping("pcd0100r.png\n", "m.txt")
    assert ei.value.line == 1


@pytest.mark.parametrize("token,expected", [(100, "pcd0100"), ("0100", "pcd0100"), ("pcd0100r.png", "pcd0100"),
                                            ("pcd1034", "pcd1034"), ("12345", "pcd12345")])
def test_normalise_image_id(token, expected):
    assert normalise_image_id(token) == expected


# --------------------------------------------------------------------------------------------
# crafted dataset roots


def write_scene(folder, num, rgb=True, depth=True, cloud=False, cpos=True, cneg=True, value=0):
    folder.mkdir(parents=True, exist_ok=True)
    stem = folder / f"pcd{num:04d}"
    if rgb:
        img = np.full((480, 640, 3), value, np.uint8)
        img[0, 0] = (10, 20, 30)  # BGR on disk
        cv2.imwrite(f"{stem}r.png", img)
    if depth:
        tifffile.imwrite(f"{stem}d.tiff", np.full((480, 640), 0.75, np.float32))
    if cloud:
        (folder / f"pcd{num:04d}.txt").write_text(
            format_pcd_ascii(np.array([[300.0, 400.0, 0.0], [0, 0, 1000.0]]), None, [640 * 2 + 3, 5]))
    if cpos:
        (folder / f"pcd{num:04d}cpos.txt").write_bytes(rect_text(RECT_A, RECT_B, eol="\r\n", trail=" ").encode())
    if cneg:
        (folder / f"pcd{num:04d}cneg.txt").write_text(rect_text(RECT_B))


def test_foldered_root_and_lazy_scene(tmp_path):
    write_scene(tmp_path / "01", 100)
    write_scene(tmp_path / "01", 101, depth=False, cneg=False, cloud=True)
    write_scene(tmp_path / "02", 205, rgb=False)
    write_scene(tmp_path / "other", 300)  # not a two-digit folder: ignored
    (tmp_path / "01" / "pcd0400d.tiff").write_bytes(b"")  # depth only: not a scene
    ds = CornellDataset(tmp_path)
    assert ds.ids == ["pcd0100", "pcd0101", "pcd0205"]
    assert ds.objects is None and len(ds) == 3 and "pcd0101" in ds and 101 in ds and "pcd0400" not in ds
    s = ds.scene("pcd0100")
    rgb = s.rgb()
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8 and tuple(rgb[0, 0]) == (30, 20, 10)
    assert s.depth().shape == (480, 640) and s.depth().dtype == np.float32
    assert s.cloud() is None and s.background_rgb() is None and s.object is None
    np.testing.assert_array_equal(s.positive_corners(), [RECT_A, RECT_B])
    pos = s.positives()
    assert len(pos) == 2 and len(s.negatives()) == 1
    assert pos[1].x == pytest.approx(20.0) and pos[1].y == pytest.approx(22.5)
    assert pos[1].width == pytest.approx(20.0) and pos[1].height == pytest.approx(5.0)
    assert pos[1].angle_rad == pytest.approx(0.0)
    # missing optional files are None, never a crash
    s1 = ds.scene(101)
    assert s1.files.depth is None and s1.depth() is None and s1.files.cneg is None
    assert len(s1.negatives()) == 0 and s1.negative_corners().shape == (0, 4, 2)
    derived = s1.depth_or_derived()
    assert derived.shape == (480, 640) and derived[2, 3] == pytest.approx(0.5) and derived[0, 5] == pytest.approx(1.0)
    assert np.isnan(derived).sum() == 480 * 640 - 2
    assert ds.scene("pcd0100").depth_or_derived()[5, 5] == pytest.approx(0.75)
    s2 = ds.scene("pcd0205")
    assert s2.rgb() is None and s2.files.rgb is None and len(s2.positives()) == 2
    # pickling is cheap (paths only) and round trips
    s.positives()
    blob = pickle.dumps(s)
    assert len(blob) < 2000
    s_back = pickle.loads(blob)
    assert s_back.id == "pcd0100" and len(s_back.positives()) == 2


def test_flat_root(tmp_path):
    write_scene(tmp_path, 100, depth=False)
    write_scene(tmp_path, 1034, rgb=False, cneg=False)
    ds = CornellDataset(tmp_path)
    assert ds.ids == ["pcd0100", "pcd1034"]
    assert ds.scene("1034").files.cpos.name == "pcd1034cpos.txt"


def test_bad_roots_and_ids(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        CornellDataset(tmp_path / "missing")
    (tmp_path / "empty" / "01").mkdir(parents=True)
    with pytest.raises(UserError, match="no Cornell scenes"):
        CornellDataset(tmp_path / "empty")
    write_scene(tmp_path / "ok", 100, depth=False)
    with pytest.raises(UserError, match="pcd0999"):
        CornellDataset(tmp_path / "ok").scene("pcd0999")


def test_z_txt_and_backgrounds_in_dataset(tmp_path):
    for n in (100, 101, 102):
        write_scene(tmp_path / "01", n, depth=False)
    (tmp_path / "processedData").mkdir()
    (tmp_path / "processedData" / "z.txt").write_text(
        "100 1 mouse a\n100 1 mouse a\n101 1 mouse b\n102 2 cup c\n103 2 cup d\n")
    bg = tmp_path / "backgrounds"
    bg.mkdir()
    cv2.imwrite(str(bg / "pcdb0002r.png"), np.full((480, 640, 3), 99, np.uint8))
    cv2.imwrite(str(bg / "pcdb_0003.png"), np.full((480, 640, 3), 7, np.uint8))
    (tmp_path / "backgroundMapping.txt").write_text(
        "pcd0100r.png pcdb0002r.png\npcd0101 pcdb_0003.png\npcd0102r.png pcdb0004r.png\n")
    ds = CornellDataset(tmp_path)
    assert ds.objects == {"pcd0100": ObjectInfo(1, "mouse"), "pcd0101": ObjectInfo(1, "mouse"),
                          "pcd0102": ObjectInfo(2, "cup")}
    assert ds.scene(102).object == ObjectInfo(2, "cup")
    assert (ds.scene(100).background_rgb() == 99).all()
    assert (ds.scene(101).background_rgb() == 7).all()
    assert ds.scene(102).background_rgb() is None  # mapped to a file that does not exist
    assert any("background 4 not found" in p.reason for p in ds.problems)


def test_inspect_dataset_counts_and_problems(tmp_path):
    write_scene(tmp_path / "01", 100, cloud=True)
    write_scene(tmp_path / "01", 101, depth=False)
    write_scene(tmp_path / "01", 102, cneg=False)
    d = tmp_path / "01"
    (d / "pcd0101cpos.txt").write_text(rect_text(RECT_A) + "nan nan\n" * 4)
    (d / "pcd0101cneg.txt").write_text("")
    (d / "pcd0102cpos.txt").write_text("1 2\n3 4\n5 6\n")
    (d / "pcd0102r.png").write_bytes(b"broken")
    (d / "pcd0102d.tiff").write_bytes(b"broken")
    (d / "pcd0102.txt").write_text("FIELDS x y z\nDATA ascii\n")
    info = inspect_dataset(CornellDataset(tmp_path))
    assert info["scenes"] == 3
    assert info["positive"] == 2 + 1  # pcd0100: 2, pcd0101: 1 (+1 NaN dropped), pcd0102 broken
    assert info["negative"] == 1
    assert info["dropped_nan"] == 1 and info["empty_files"] == 1
    assert info["missing"] == {"rgb": 0, "depth": 1, "cloud": 1, "cpos": 0, "cneg": 1,
                               "background": 3, "z": 3}
    files = sorted((p["file"].rsplit("/", 1)[-1], p["reason"]) for p in info["problems"])
    assert [f for f, _ in files] == ["pcd0102.txt", "pcd0102cpos.txt", "pcd0102d.tiff", "pcd0102r.png"]
    assert "line 3" in dict(files)["pcd0102cpos.txt"]
    quick = inspect_dataset(CornellDataset(tmp_path), decode_images=False)
    assert len(quick["problems"]) == 2


# --------------------------------------------------------------------------------------------
# the real sample (pcd0100..pcd0129). Counts from an independent plain-Python count of the
# files: 144 positive and 88 negative rectangles, no NaN rectangle, no empty file.


def test_cornell_sample_counts(cornell_sample):
    ds = CornellDataset(cornell_sample)
    assert len(ds) == 30 and ds.ids[0] == "pcd0100" and ds.ids[-1] == "pcd0129"
    assert ds.objects is None
    assert sum(len(ds.scene(i).positives()) for i in ds.ids) == 144
    assert sum(len(ds.scene(i).negatives()) for i in ds.ids) == 88
    s = ds.scene("pcd0100")
    d = s.depth()
    assert d.shape == (480, 640) and d.dtype == np.float32 and np.isfinite(d).all()
    assert s.rgb().shape == (480, 640, 3) and s.cloud() is None and s.background_rgb() is None
    np.testing.assert_allclose(s.positive_corners()[0], [[253, 319.7], [309, 324], [307, 350], [251, 345.7]])


def test_cornell_sample_inspect(cornell_sample):
    info = inspect_dataset(CornellDataset(cornell_sample))
    assert (info["scenes"], info["positive"], info["negative"]) == (30, 144, 88)
    assert info["dropped_nan"] == 0 and info["empty_files"] == 0 and info["problems"] == []
    assert info["missing"] == {"rgb": 0, "depth": 0, "cloud": 30, "cpos": 0, "cneg": 0,
                               "background": 30, "z": 30}


def test_bad_z_txt_line_is_a_problem_not_a_crash(tmp_path):
    write_scene(tmp_path / "01", 100, depth=False)
    write_scene(tmp_path / "01", 101, depth=False)
    (tmp_path / "z.txt").write_text("100 5 cup p\n101 x cup p\n")
    ds = CornellDataset(tmp_path)
    assert ds.scene(100).object == ObjectInfo(5, "cup") and ds.scene(101).object is None
    info = inspect_dataset(ds)
    assert info["missing"]["z"] == 1
    assert [(p["file"], p["reason"][:7]) for p in info["problems"]] == [(str(tmp_path / "z.txt"), "line 2:")]


def test_synthetic_set_reads_cleanly(request):
    """The synthetic generator's output is a valid Cornell layout for the reader."""
    import toolkit.synth as synth
    if not hasattr(synth, "generate_dataset"):
        pytest.skip("toolkit.synth.generate_dataset not available yet")
    ds = CornellDataset(request.getfixturevalue("synth_root"))
    info = inspect_dataset(ds)
    assert info["problems"] == [] and info["scenes"] == len(ds) > 0
    assert info["positive"] > 0
    s = ds.scene(ds.ids[0])
    assert s.rgb().shape == (480, 640, 3)
    d = s.depth_or_derived()
    assert d is None or d.shape == (480, 640)
    if s.files.cloud is not None:
        c = s.cloud()
        assert len(c) > 0 and c.organized().shape == (480, 640, 3)


@pytest.mark.parametrize("token", ["inf", "-Infinity", "1e999"])
def test_parse_rects_infinite_coordinate_names_the_line(token):
    text = f"1 2\n3 4\n{token} 6\n7 8\n"
    with pytest.raises(InputFileError, match="infinite coordinate") as e:
        parse_rects(text, source="x/pcd0101cpos.txt")
    assert e.value.line == 3 and "pcd0101cpos.txt" in str(e.value)


def test_a_scenes_inputs_digest_follows_its_files_and_its_object(tmp_path):
    d = tmp_path / "01"
    d.mkdir()
    cv2.imwrite(str(d / "pcd0100r.png"), np.zeros((48, 64, 3), np.uint8))
    (d / "pcd0100cpos.txt").write_text(rect_text(RECT_B))
    (tmp_path / "z.txt").write_text("100 7 phone pcd0100.png\n")
    before = CornellDataset(tmp_path).scene("pcd0100").inputs_digest()
    assert CornellDataset(tmp_path).scene("pcd0100").inputs_digest() == before
    (tmp_path / "z.txt").write_text("100 7 ball pcd0100.png\n")  # another category
    changed = CornellDataset(tmp_path).scene("pcd0100").inputs_digest()
    assert changed != before
    (d / "pcd0100cpos.txt").write_text(rect_text(RECT_B) + rect_text(RECT_B))  # an edited label file
    assert CornellDataset(tmp_path).scene("pcd0100").inputs_digest() != changed
