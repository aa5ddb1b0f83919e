"""Segmentation: drawn scenes with known masks per source, component choice, Cornell sample."""

from __future__ import annotations

import cv2
import numpy as np

from toolkit.segment import (
    SegmentConfig,
    largest_object_component,
    rgb_distance,
    segment_background,
    segment_depth,
    segment_image_mask,
    segment_rgb,
)

H, W = 480, 640


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def table_rgb(seed=0):
    """Light table top with a lightness gradient, dark surround at the sides, noise."""
    rng = np.random.default_rng(seed)
    img = np.zeros((H, W, 3), np.float64)
    grad = np.linspace(215, 240, W)[None, :, None]
    img[:] = grad
    img[:, :40] = 60
    img[:, -40:] = 70
    img += rng.normal(0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def object_mask():
    m = np.zeros((H, W), np.uint8)
    cv2.rectangle(m, (280, 200), (379, 259), 1, -1)  # 100 x 60
    return m.astype(bool)


def with_object(img, mask, colour=(40, 60, 150)):
    out = img.copy()
    out[mask] = colour
    return out


def tilted_range(mask=None, height_m=0.03):
    """Range image of a tilted plane (about 1 m away) with a box standing on it."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    r = 1.0 + 0.0004 * (v - 240) + 0.0001 * (u - 320) + 2e-7 * (u - 320) ** 2
    if mask is not None:
        r = np.where(mask, r - height_m, r)
    return r.astype(np.float32)


class FakeScene:
    def __init__(self, rgb, depth=None, background=None):
        self._rgb, self._depth, self._bg = rgb, depth, background

    def rgb(self):
        return self._rgb

    def depth(self):
        return self._depth

    def cloud(self):
        return None

    def background_rgb(self):
        return self._bg


def test_rgb_alone_finds_the_object():
    truth = object_mask()
    m = segment_rgb(with_object(table_rgb(), truth))
    assert iou(m, truth) > 0.95


def lit(img, gains):
    """``img`` under a camera gain per channel (an exposure, a light's colour), 8-bit."""
    return np.clip(img.astype(np.float64) * np.asarray(gains), 0, 255).astype(np.uint8)


def test_rgb_under_a_warm_cast_finds_the_object():
    """A warm light gives the table a chroma above 20 (the old grey seed then held no table
    pixel); the table is seeded around its own median colour instead."""
    truth = object_mask()
    img = lit(with_object(table_rgb(), truth, (90, 85, 80)), (1.12, 1.0, 0.78))
    _, info = rgb_distance(img)
    assert info["inlier_frac"] > 0.5
    assert iou(segment_rgb(img), truth) > 0.95


def test_rgb_in_a_dim_room_measures_distances_as_on_a_lit_table():
    """At 0.55 exposure a grey object's Lab distance to the table falls below ``rgb_thresh``;
    scaled to a table of ``min_table_lightness`` it is found as in the lit scene."""
    truth = object_mask()
    scene = with_object(table_rgb(), truth, (90, 85, 80))
    dim = lit(scene, (0.55, 0.55, 0.55))
    d_lit, info_lit = rgb_distance(scene)
    d_dim, info_dim = rgb_distance(dim)
    assert info_lit["table_lightness"] > 85 and 45 < info_dim["table_lightness"] < 60
    # a table lit at least as the sample's is measured as it is
    assert np.array_equal(d_lit, rgb_distance(scene, SegmentConfig(min_table_lightness=0))[0])
    assert np.median(rgb_distance(dim, SegmentConfig(min_table_lightness=0))[0][truth]) < SegmentConfig().rgb_thresh
    assert abs(np.median(d_dim[truth]) / np.median(d_lit[truth]) - 1) < 0.15
    assert iou(segment_rgb(dim), truth) > 0.95
    assert not segment_rgb(dim, SegmentConfig(min_table_lightness=0)).any()


def test_depth_finds_box_on_tilted_plane():
    truth = object_mask()
    m = segment_depth(tilted_range(truth))
    assert iou(m, truth) > 0.97


def test_background_difference():
    truth = object_mask()
    bg = table_rgb(1)
    m = segment_background(with_object(bg, truth), bg)
    assert iou(m, truth) > 0.97


def test_scene_prefers_background_then_depth_then_rgb():
    truth = object_mask()
    rgb = with_object(table_rgb(), truth)
    assert segment_image_mask(FakeScene(rgb, tilted_range(truth), table_rgb())).source == "background"
    seg = segment_image_mask(FakeScene(rgb, tilted_range(truth)))
    assert seg.source == "depth" and iou(seg.mask, truth) > 0.95
    seg = segment_image_mask(FakeScene(rgb))
    assert seg.source == "rgb" and iou(seg.mask, truth) > 0.95
    # a depth image with nothing above the table hands over to RGB
    seg = segment_image_mask(FakeScene(rgb, tilted_range()))
    assert seg.source == "rgb" and "rejected" in seg.info["tried"]["depth"]


def test_component_choice_and_hole_filling():
    m = np.zeros((H, W), bool)
    m[:, :30] = True  # the surround at the border
    m[0:40, 100:600] = True  # the wall at the top border
    m[300:310, 500:510] = True  # speck far off-centre
    m[200:260, 280:380] = True  # the object, with a hole
    m[220:230, 300:310] = False
    out = largest_object_component(m, SegmentConfig())
    expected = np.zeros((H, W), bool)
    expected[200:260, 280:380] = True
    assert iou(out, expected) > 0.99


def test_empty_mask_gives_none_source():
    seg = segment_image_mask(FakeScene(table_rgb()))
    assert seg.source == "none" and not seg.mask.any()


def test_cornell_sample_grasp_centres_inside_mask(cornell_sample):
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(cornell_sample)
    inside = total = 0
    for image_id in ds.ids[::3]:
        scene = ds.scene(image_id)
        seg = segment_image_mask(scene)
        g = scene.positives().data
        cols = np.clip(np.round(g[:, 0]).astype(int), 0, W - 1)
        rows = np.clip(np.round(g[:, 1]).astype(int), 0, H - 1)
        inside += int(seg.mask[rows, cols].sum())
        total += len(g)
    assert total > 0
    assert inside / total >= 0.9


class LitScene:
    """A Cornell scene seen under other light: its RGB times ``gains`` per channel, depth as taken."""

    def __init__(self, scene, gains):
        self._scene, self._gains = scene, gains

    def rgb(self):
        return lit(self._scene.rgb(), self._gains)

    def depth(self):
        return self._scene.depth()

    def cloud(self):
        return None

    def background_rgb(self):
        return None


def test_cornell_sample_in_a_dim_room_or_warm_light_segments_as_lit(cornell_sample):
    """Sample scenes whose masks were lost at 0.6 exposure (the colour cue's distances shrank, so
    the depth object or a fragment won) or under a warm cast (the grey table seed held no
    pixel) keep the mask they have as taken."""
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(cornell_sample)
    cases = [(i, (0.6, 0.6, 0.6)) for i in ("pcd0107", "pcd0108", "pcd0109", "pcd0118", "pcd0129")]
    cases += [(i, (1.15, 1.0, 0.85)) for i in ("pcd0106", "pcd0118")]
    for image_id, gains in cases:
        scene = ds.scene(image_id)
        as_taken = segment_image_mask(scene).mask
        assert iou(segment_image_mask(LitScene(scene, gains)).mask, as_taken) > 0.9, (image_id, gains)


def test_hole_policy():
    ring = np.zeros((H, W), np.uint8)
    cv2.circle(ring, (320, 240), 60, 1, -1)
    cv2.circle(ring, (320, 240), 30, 0, -1)  # a 2800 px opening (a roll of tape)
    ring = ring.astype(bool)
    speck = ring.copy()
    speck[240 + 40:240 + 44, 320:324] = False  # a 16 px noise hole in the ring itself
    filled_all = largest_object_component(speck, SegmentConfig())
    assert filled_all[240, 320] and filled_all[242 + 40, 322]
    keep_big = largest_object_component(speck, SegmentConfig(max_hole_px=400))
    assert not keep_big[240, 320] and keep_big[242 + 40, 322]


# --------------------------------------------------------------------------------------------
# rules of issue 14: every cue, cross-checked


def flat_range(mask=None, height_m=0.03, seed=0):
    """Range image of a tilted table with sensor noise (sigma 0.7 mm) and an object on it."""
    rng = np.random.default_rng(seed)
    r = tilted_range().astype(np.float64) + rng.normal(0.0, 0.0007, (H, W))
    if mask is not None:
        r = np.where(mask, r - height_m, r)
    return r.astype(np.float32)


def stick_mask():
    m = np.zeros((H, W), np.uint8)
    cv2.line(m, (250, 260), (400, 220), 1, 9)  # a 9 px wide stick, 155 px long
    return m.astype(bool)


def test_pale_thin_stick_is_found_from_weak_depth_and_weak_colour_together():
    truth = stick_mask()
    table = table_rgb()
    rgb = table.copy()
    rgb[truth] = np.clip(table[truth].astype(int) - (40, 30, 5), 0, 255)  # Lab distance ~14 < rgb_thresh
    depth = flat_range(truth, height_m=0.004)  # 4 mm: below min_height_m (6 mm)
    seg = segment_image_mask(FakeScene(rgb, depth))
    assert seg.source == "depth" and iou(seg.mask, truth) > 0.6
    # neither cue alone is enough
    assert iou(segment_rgb(rgb), truth) < 0.3
    cfg = SegmentConfig(fuse_rgb=False)
    assert iou(segment_image_mask(FakeScene(rgb, depth), cfg).mask, truth) < 0.3


def test_depth_speck_beside_a_large_colour_object_hands_over_to_colour():
    flat = object_mask()  # a 100 x 60 dark sheet lying flat: no height
    speck = np.zeros((H, W), bool)
    speck[150:160, 200:210] = True  # 10 x 10 px of depth noise 2 cm high, apart from it
    rgb = with_object(table_rgb(), flat)
    seg = segment_image_mask(FakeScene(rgb, flat_range(speck, height_m=0.02)))
    assert seg.source == "rgb" and seg.info["cue"] == "rgb (depth apart)"
    assert iou(seg.mask, flat) > 0.9 and not seg.mask[speck].any()
    assert "handed over" in seg.info["tried"]["depth"]


def test_agreeing_cues_give_high_confidence_and_the_cue_is_recorded():
    truth = object_mask()
    seg = segment_image_mask(FakeScene(with_object(table_rgb(), truth), flat_range(truth)))
    assert seg.info["cue"] == "depth+rgb" and seg.info["confidence"] > 0.9
    only_rgb = segment_image_mask(FakeScene(with_object(table_rgb(), truth)))
    assert only_rgb.info["cue"] == "rgb" and only_rgb.info["confidence"] == 0.5


def test_object_touching_the_border_is_kept_the_surround_is_not():
    m = np.zeros((H, W), bool)
    m[380:480, 300:380] = True  # a box reaching the bottom border
    rgb = with_object(table_rgb(), m)
    seg = segment_image_mask(FakeScene(rgb, flat_range(m, height_m=0.05)))
    assert iou(seg.mask, m) > 0.9
    assert not largest_object_component(m, SegmentConfig(border_penalty=0.0)).any()


def test_table_coloured_depth_noise_is_probable_foreground_and_removed():
    truth = object_mask()
    noise = np.zeros((H, W), bool)
    noise[230:250, 380:430] = True  # table-coloured bump attached to the object, 8 mm high
    depth = flat_range(truth, height_m=0.03)
    depth = np.where(noise, depth - 0.008, depth).astype(np.float32)
    rgb = with_object(table_rgb(), truth)
    seg = segment_image_mask(FakeScene(rgb, depth))
    assert seg.mask[noise].mean() < 0.2 and iou(seg.mask, truth) > 0.9
    sure = segment_image_mask(FakeScene(rgb, depth), SegmentConfig(sure_height_m=0.0))
    assert sure.mask[noise].mean() > 0.5  # every depth seed sure: the noise can never go


def test_background_difference_is_joined_by_the_depth_of_a_clear_glass():
    truth = np.zeros((H, W), np.uint8)
    cv2.circle(truth, (320, 240), 40, 1, -1)
    truth = truth.astype(bool)
    bg = table_rgb(1)
    rgb = bg.copy()
    rim = truth & ~cv2.erode(truth.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    crescent = rim & (np.mgrid[0:H, 0:W][1] < 320)
    rgb[crescent] = (90, 90, 110)  # only the shadowed rim differs from the empty table
    only_bg = segment_image_mask(FakeScene(rgb, None, bg))
    assert only_bg.source == "background" and iou(only_bg.mask, truth) < 0.5
    seg = segment_image_mask(FakeScene(rgb, flat_range(truth, height_m=0.09), bg))
    assert seg.info["cue"] == "background+depth" and iou(seg.mask, truth) > 0.9


def goggles_masks():
    """Goggles lying flat: two lenses joined by a bridge, their strap a ring 8 px wide round a
    loop of table (radius 70); returns (object, loop) masks."""
    obj = np.zeros((H, W), np.uint8)
    cv2.circle(obj, (320, 240), 70, 1, 8)  # the strap
    cv2.ellipse(obj, (285, 240), (30, 22), 0, 0, 360, 1, -1)  # lenses
    cv2.ellipse(obj, (355, 240), (30, 22), 0, 0, 360, 1, -1)
    cv2.rectangle(obj, (310, 234), (330, 246), 1, -1)  # bridge
    filled = np.zeros((H, W), np.uint8)
    cv2.circle(filled, (320, 240), 74, 1, -1)
    return obj.astype(bool), filled.astype(bool) & ~obj.astype(bool)


def test_a_strap_loop_showing_the_table_in_colour_and_depth_stays_a_hole():
    obj, loop = goggles_masks()
    rgb = with_object(table_rgb(), obj)
    height = np.where(obj, 0.008, 0.0)  # a strap and frames lying flat, 8 mm high
    seg = segment_image_mask(FakeScene(rgb, flat_range(height > 0, height_m=0.008)))
    assert seg.info["table_holes_px"] > 0.8 * loop.sum()
    assert iou(seg.mask, obj) > 0.85 and seg.mask[loop].mean() < 0.1
    # off: every hole filled (the old behaviour)
    filled = segment_image_mask(FakeScene(rgb, flat_range(height > 0, height_m=0.008)),
                                SegmentConfig(table_hole_min_px=0))
    assert filled.mask[loop].mean() > 0.9
    # the same ring 9 cm tall (a glass's rim) keeps its opening filled: grasped across the rim
    tall = segment_image_mask(FakeScene(rgb, flat_range(obj, height_m=0.09)))
    assert "table_holes_px" not in tall.info and tall.mask[loop].mean() > 0.9
    # without depth colour alone never opens a hole (a clear lens looks like the table)
    assert segment_image_mask(FakeScene(rgb)).mask[loop].mean() > 0.9


def test_a_glass_seen_from_above_keeps_its_table_coloured_floor():
    # a clear glass: its floor shows the table in colour and depth; its inner wall rises from a
    # low foot (3 px, 10 mm) to the rim (9 cm). The rim is measured over 8 px, past the foot:
    # the floor stays filled, a hand closes across the rim
    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx - 320.0, yy - 240.0)
    obj, floor, foot = r <= 40, r <= 28, (r > 28) & (r <= 30.5)
    height = np.where(floor, 0.001, np.where(foot, 0.010, np.where(obj, 0.09, 0.0)))
    rgb = with_object(table_rgb(), obj & ~floor)
    depth = (flat_range() - height).astype(np.float32)
    seg = segment_image_mask(FakeScene(rgb, depth))
    assert "table_holes_px" not in seg.info and seg.mask[floor].mean() > 0.9
    # measured over the foot alone (the old 4 px rim) the floor opened as a false hole
    narrow = segment_image_mask(FakeScene(rgb, depth), SegmentConfig(table_hole_rim_px=4))
    assert narrow.info["table_holes_px"] > 0.8 * floor.sum() and narrow.mask[floor].mean() < 0.2


def test_a_clear_glass_whose_depth_the_sensor_sees_through_is_closed_from_its_pieces():
    # a glass's rim (radius 40, 9 px wall) reads raised only in scattered 6 px blocks (the rest
    # of it, and its table-coloured floor, show the table's depth): the pieces are joined
    from toolkit.segment import depth_pieces_object

    disc = np.zeros((H, W), np.uint8)
    cv2.circle(disc, (320, 240), 40, 1, -1)
    disc = disc.astype(bool)
    rim = disc & ~cv2.erode(disc.astype(np.uint8), np.ones((19, 19), np.uint8)).astype(bool)
    rng = np.random.default_rng(3)
    blocks = np.kron(rng.random((H // 6 + 1, W // 6 + 1)) < 0.45, np.ones((6, 6), bool))[:H, :W]
    pieces = rim & blocks
    assert cv2.connectedComponents(pieces.astype(np.uint8))[0] - 1 >= 6
    cfg = SegmentConfig()
    alone = largest_object_component(pieces, cfg)
    joined = depth_pieces_object(pieces, cfg)
    assert iou(alone, disc) < 0.3 and iou(joined, disc) > 0.85
    # a solid object with a few specks beside it is left as it was, and so is a concave one
    # (a U of two 10 px bars 30 px apart) with four specks of noise near it
    solid = disc.copy()
    solid[100:104, 100:104] = solid[400:403, 500:503] = True
    assert np.array_equal(depth_pieces_object(solid, cfg), largest_object_component(solid, cfg))
    u = np.zeros((H, W), bool)
    u[200:280, 300:310] = u[200:280, 340:350] = u[270:280, 300:350] = True
    for x, y in ((290, 190), (360, 190), (320, 300), (280, 285)):
        u[y:y + 3, x:x + 3] = True
    assert cv2.connectedComponents(u.astype(np.uint8))[0] - 1 >= 5
    assert np.array_equal(depth_pieces_object(u, cfg), largest_object_component(u, cfg))
    # the broken rim beside a large blob touching the border (the surround) is still closed
    blob = np.zeros((H, W), bool)
    blob[:, 0:262] = True  # the surround along the left border, 18 px from the rim
    assert iou(depth_pieces_object(pieces | blob, cfg), disc) > 0.85
    # end to end, from the range image of such a glass (its rim raised in 65 % of the blocks)
    denser = rim & np.kron(rng.random((H // 6 + 1, W // 6 + 1)) < 0.65, np.ones((6, 6), bool))[:H, :W]
    assert iou(segment_depth(flat_range(denser, height_m=0.09), SegmentConfig(fragment_close_px=0)), disc) < 0.5
    assert iou(segment_depth(flat_range(denser, height_m=0.09), cfg), disc) > 0.8


def test_a_see_through_glass_keeps_its_opening_filled_though_its_rim_reads_the_table(monkeypatch):
    # a clear glass (radius 40, 9 px wall) seen from above: the wall is a little darker than the
    # table, its opening shows the table in colour, and the depth sensor sees through the wall
    # in blocks (raised 9 cm in about a third of them, as in the synthetic glasses) and through the opening. The depth object
    # comes in pieces and is closed; its rim then reads mostly the table, which alone would
    # open the glass's opening as a strap loop's
    import toolkit.segment as seg_mod

    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx - 320.0, yy - 240.0)
    glass, opening = r <= 40, r <= 31
    wall = glass & ~opening
    rng = np.random.default_rng(5)
    blocks = np.kron(rng.random((H // 6 + 1, W // 6 + 1)) < 0.35, np.ones((6, 6), bool))[:H, :W]
    rgb = with_object(table_rgb(), wall, colour=(170, 170, 185))
    depth = flat_range(wall & blocks, height_m=0.09)
    seg = segment_image_mask(FakeScene(rgb, depth))
    assert seg.info["table_holes_kept_filled_px"] > 0.8 * opening.sum() and "table_holes_px" not in seg.info
    assert iou(seg.mask, glass) > 0.85 and seg.mask[opening].mean() > 0.9
    # had the pieces not told that the sensor sees through it, the opening would be a hole
    orig = seg_mod.depth_object_in_pieces
    monkeypatch.setattr(seg_mod, "depth_object_in_pieces", lambda cand, cfg=None: (orig(cand, cfg)[0], False))
    opened = segment_image_mask(FakeScene(rgb, depth))
    assert opened.info["table_holes_px"] > 0.8 * opening.sum() and opened.mask[opening].mean() < 0.2
