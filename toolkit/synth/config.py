"""Every tunable of the synthetic scene generator, as dataclasses (YAML: ``configs/synth.yaml``).

Ranges are ``[low, high]`` lists sampled uniformly. Lengths are metres (``_m``), angles degrees
(``_deg``), pixel quantities ``_px``; colours and albedos are in ``[0, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from toolkit.config import num
from toolkit.errors import UserError

# Object library: category -> (shape class, parameter ranges). Every category belongs to one
# parametric shape class of :mod:`toolkit.synth.shapes`; its parameters are sampled once per
# object (an object appears in several scenes, as in Cornell).
DEFAULT_CATEGORIES: dict[str, dict] = {
    "remote": {"shape": "box", "length_m": [0.14, 0.20], "width_m": [0.040, 0.055], "height_m": [0.018, 0.026]},
    "phone": {"shape": "box", "length_m": [0.11, 0.15], "width_m": [0.055, 0.075], "height_m": [0.008, 0.012]},
    "book": {"shape": "box", "length_m": [0.12, 0.17], "width_m": [0.060, 0.085], "height_m": [0.015, 0.030]},
    "marker": {"shape": "cylinder_lying", "radius_m": [0.008, 0.011], "length_m": [0.11, 0.14]},
    "can": {"shape": "cylinder_lying", "radius_m": [0.026, 0.033], "length_m": [0.09, 0.12]},
    "cup": {"shape": "cylinder_standing", "radius_m": [0.030, 0.040], "height_m": [0.07, 0.10]},
    "bottle": {"shape": "bottle", "radius_m": [0.024, 0.034], "height_m": [0.14, 0.20]},
    "ball": {"shape": "sphere", "radius_m": [0.026, 0.040]},
    "mug": {"shape": "mug", "radius_m": [0.034, 0.044], "height_m": [0.08, 0.10],
            "handle_radius_m": [0.022, 0.028], "handle_thickness_m": [0.005, 0.008]},
    "tape": {"shape": "ring", "radius_m": [0.042, 0.055], "wall_m": [0.011, 0.018], "height_m": [0.020, 0.045]},
    "triangle block": {"shape": "prism", "radius_m": [0.035, 0.055], "height_m": [0.02, 0.04]},
    "bracket": {"shape": "l_shape", "length_m": [0.08, 0.13], "width_m": [0.020, 0.035], "height_m": [0.010, 0.030]},
    "soap": {"shape": "ellipse", "length_m": [0.08, 0.11], "width_m": [0.050, 0.070], "height_m": [0.020, 0.035]},
    "pen": {"shape": "stick", "length_m": [0.12, 0.15], "radius_m": [0.0045, 0.0065]},
    "spoon": {"shape": "spoon", "length_m": [0.13, 0.17], "width_m": [0.010, 0.014], "bowl_m": [0.035, 0.045],
              "height_m": [0.005, 0.008]},
    "toy block": {"shape": "convex_polygon", "radius_m": [0.030, 0.048], "height_m": [0.015, 0.040]},
    "toy star": {"shape": "nonconvex_polygon", "radius_m": [0.035, 0.055], "height_m": [0.012, 0.030]},
    "sponge": {"shape": "rounded_rect", "length_m": [0.09, 0.12], "width_m": [0.050, 0.070], "height_m": [0.020, 0.040],
               "corner_radius_m": [0.008, 0.016]},
}

# The hard classes of real Cornell scenes beyond its sample (issue 14): tall printed boxes seen in
# perspective, pale / clear / thin objects close to the table's colour, and non-convex objects
# with straps and handles, and spring clips (``lever_share``: the share of the length that is
# lever; ``lever_gap_m``: the gap between the lever ends). Available to every config (``category_weights`` picks them, see
# ``configs/synth-hard.yaml``) but not in the default mix, so seeded default sets stay as they
# were. ``colour_value`` / ``colour_saturation`` override the object's colour ranges (HSV);
# ``depth_through`` makes the depth sensor see through the object (:data:`SENSOR_KEYS`).
HARD_CATEGORIES: dict[str, dict] = {
    "tall box": {"shape": "tall_box", "length_m": [0.07, 0.10], "width_m": [0.040, 0.060],
                 "height_m": [0.10, 0.16]},
    "toothbrush": {"shape": "stick", "length_m": [0.16, 0.19], "radius_m": [0.0040, 0.0055],
                   "colour_value": [0.80, 0.95], "colour_saturation": [0.02, 0.15]},
    "white tube": {"shape": "cylinder_lying", "radius_m": [0.010, 0.015], "length_m": [0.12, 0.16],
                   "colour_value": [0.85, 0.97], "colour_saturation": [0.01, 0.06]},
    "clear glass": {"shape": "cylinder_standing", "radius_m": [0.030, 0.038], "height_m": [0.08, 0.11],
                    "colour_value": [0.82, 0.95], "colour_saturation": [0.01, 0.05],
                    "depth_through": [0.5, 0.8]},
    "hairbrush": {"shape": "hairbrush", "length_m": [0.20, 0.24], "width_m": [0.020, 0.028],
                  "height_m": [0.012, 0.018], "head_m": [0.07, 0.09], "head_width_m": [0.055, 0.070]},
    "goggles": {"shape": "goggles", "lens_m": [0.050, 0.060], "lens_height_m": [0.036, 0.044],
                "bridge_m": [0.012, 0.020], "height_m": [0.020, 0.030], "strap_m": [0.008, 0.012],
                "strap_reach_m": [0.06, 0.09]},
    "strap camera": {"shape": "strap_camera", "length_m": [0.10, 0.12], "width_m": [0.045, 0.060],
                     "height_m": [0.055, 0.070], "strap_m": [0.008, 0.012], "strap_reach_m": [0.05, 0.08]},
    "clip": {"shape": "clip", "length_m": [0.07, 0.11], "width_m": [0.012, 0.020], "height_m": [0.010, 0.018],
             "lever_share": [0.38, 0.5], "lever_gap_m": [0.006, 0.014]},
}
COLOUR_KEYS = ("colour_value", "colour_saturation")
#: ``depth_through``: the share of a transparent object's pixels where the depth sensor's light
#: passes through it and the table behind is measured (a Kinect on clear glass), in blocks of
#: ``SEE_THROUGH_BLOCK_PX``; the image and the truth still show the object.
SENSOR_KEYS = ("depth_through",)
SEE_THROUGH_BLOCK_PX = 6


@dataclass
class CameraConfig:
    """Pinhole camera over the table (Kinect-like)."""

    width_px: int = num(640, 32, 8192)
    height_px: int = num(480, 32, 8192)
    focal_px: list[float] = num([570.0, 600.0], 10.0, 1e5, pair=True)
    distance_m: list[float] = num([0.68, 0.80], 0.1, 20.0, pair=True)  # camera centre to look-at point
    tilt_deg: list[float] = num([4.0, 14.0], 0.0, 60.0, pair=True)  # optical axis from vertical
    roll_deg: list[float] = num([-6.0, 6.0], -90.0, 90.0, pair=True)
    principal_jitter_px: float = num(4.0, 0.0, 1000.0)


@dataclass
class TableConfig:
    """White table board on a darker floor, one light, the object placement."""

    size_x_m: list[float] = num([0.72, 0.90], 0.05, 20.0, pair=True)
    size_y_m: list[float] = num([0.55, 0.70], 0.05, 20.0, pair=True)
    offset_m: list[float] = num([0.06, 0.05], 0.0, 5.0, length=2)  # board centre jitter (x, y)
    thickness_m: float = num(0.012, 0.0, 1.0)
    table_albedo: list[float] = num([0.90, 0.97], 0.0, 1.0, pair=True)
    table_tint: float = num(0.03, 0.0, 1.0)  # per-channel jitter of the white
    floor_albedo: list[float] = num([0.22, 0.42], 0.0, 1.0, pair=True)
    floor_texture: float = num(0.25, 0.0, 1.0)  # relative amplitude of the floor's blotchy texture
    light_elevation_deg: list[float] = num([55.0, 80.0], 0.0, 90.0, pair=True)
    # the camera's exposure gain and the light's colour (its white balance), per session: 1 and
    # 0 render the scene as lit; configs/synth-lighting.yaml varies them (dim, warm, cool rooms)
    exposure: list[float] = num([1.0, 1.0], 0.0, 10.0, pair=True)
    illuminant_tint: float = num(0.0, 0.0, 1.0)  # per-channel jitter of the light's colour
    ambient: float = num(0.42, 0.0, 2.0)
    diffuse: float = num(0.62, 0.0, 2.0)
    specular: float = num(0.18, 0.0, 2.0)
    shininess: float = num(30.0, 0.0, 1000.0)
    shadow_strength: float = num(0.28, 0.0, 1.0)
    shadow_blur_px: float = num(5.0, 0.0, 100.0)
    vignetting: float = num(0.18, 0.0, 1.0)
    placement_m: list[float] = num([0.09, 0.06], 0.0, 5.0, length=2)  # object centre jitter (x, y)
    image_margin_px: int = num(30, 0, 1000)  # the object silhouette keeps this far from the image border
    scenes_per_background: int = num(5, 1, 100_000)  # scenes sharing one camera/table/light "session"


@dataclass
class NoiseConfig:
    """Sensor noise and depth holes."""

    rgb_sigma: float = num(2.5, 0.0, 255.0)  # gaussian noise, 0..255 units
    rgb_blur_px: float = num(0.7, 0.0, 100.0)  # gaussian blur sigma before noise
    depth_sigma_m: float = num(0.0012, 0.0, 1.0)  # at 0.4 m
    depth_sigma_quad: float = num(0.0019, 0.0, 1.0)  # extra sigma per (z - 0.4 m)^2
    edge_hole_prob: float = num(0.45, 0.0, 1.0)  # object border pixels without depth
    shadow_band_px: int = num(4, 0, 1000)  # Kinect parallax band left of the object with no depth
    shadow_band_prob: float = num(0.8, 0.0, 1.0)
    dropout_prob: float = num(0.002, 0.0, 1.0)  # isolated missing pixels anywhere


@dataclass
class ObjectConfig:
    """The object library: which categories, how often, how many scenes per object."""

    category_weights: dict = field(default_factory=lambda: {k: 1.0 for k in DEFAULT_CATEGORIES})
    categories: dict = field(default_factory=dict)  # per-category overrides of DEFAULT_CATEGORIES
    scenes_per_object: int = num(4, 1, 100_000)
    size_scale: list[float] = num([0.92, 1.08], 0.1, 10.0, pair=True)  # per-object scale
    saturation: list[float] = num([0.25, 0.9], 0.0, 1.0, pair=True)
    value: list[float] = num([0.12, 0.85], 0.0, 1.0, pair=True)
    pattern_weights: dict = field(default_factory=lambda: {"plain": 0.4, "label": 0.25, "stripes": 0.15,
                                                           "two_tone": 0.2})


@dataclass
class GraspConfig:
    """Ground-truth grasp rectangles."""

    max_opening_m: float = num(0.10, 0.001, 2.0)  # gripper stroke: wider rectangles are negatives ("too_wide")
    margin_frac: list[float] = num([0.15, 0.35], 0.0, 1.0, pair=True)  # of the object width, per side
    margin_min_px: float = num(4.0, 0.0, 1000.0)
    jaw_ratio: list[float] = num([0.3, 0.5], 0.01, 10.0, pair=True)  # jaw size / opening
    # ... but never a smaller jaw than this (metres at the grasp's depth): Cornell's labellers
    # draw the jaw about the gripper's size whatever the opening (the sample's jaws are 15-31 px,
    # median 22 px, 10th percentile 15.5 px), so a pen's or a toothbrush's rectangle is no
    # 5 px sliver; 0 keeps the ratio alone (before 2026-12-16)
    jaw_min_m: float = num(0.018, 0.0, 1.0)
    parallel_tol_deg: float = num(12.0, 0.0, 90.0)  # faces this close to antiparallel count as parallel
    positives_per_scene: list[int] = num([3, 8], 1, 1000, pair=True)  # drawn per scene
    variant_angle_deg: float = num(10.0, 0.0, 90.0)  # extra positives: a candidate turned by up to this
    max_negatives: int = num(4, 0, 1000)


@dataclass
class TruthConfig:
    """Edges and corners extracted from the exact silhouette polygon."""

    min_edge_px: float = num(16.0, 0.0, 1e5)  # straight outline pieces at least this long are edges (= convert edges min_edge_len_px)
    sharp_corner_deg: float = num(25.0, 0.0, 180.0)  # a polygon vertex turning at least this much is a corner
    curved_corner_max_deg: float = num(135.0, 0.0, 180.0)  # a smooth bend between two edges up to this is a corner
    chord_px: float = num(4.0, 0.1, 1000.0)  # tessellation of curved surfaces (chord length in the image)
    corner_merge_px: float = num(6.0, 0.0, 1e5)  # sharp vertices joined by a shorter side (a bevel) are one corner


@dataclass
class OutputConfig:
    """File formats."""

    cloud_decimals: int = num(3, 0, 9)
    cloud_floor: bool = False  # floor pixels become points too (Cornell-like but bigger files)
    write_clouds: bool = True  # pcdXXXX.txt (~12 MB each); false: images, depth and labels only
    rect_decimals: int = num(2, 0, 9)
    crlf: bool = True  # cpos/cneg line ends, like Cornell
    scenes_per_folder: int = num(100, 1, 100)  # Cornell's folders hold 100 scenes
    first_number: int = num(100, 0, 9999)  # pcd0100 is the first scene, like Cornell
    preview_scenes: int = num(12, 0, 10000)


@dataclass
class SynthConfig:
    """All settings of :func:`toolkit.synth.generate_dataset` (``configs/synth.yaml``)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    table: TableConfig = field(default_factory=TableConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    objects: ObjectConfig = field(default_factory=ObjectConfig)
    grasps: GraspConfig = field(default_factory=GraspConfig)
    truth: TruthConfig = field(default_factory=TruthConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self) -> None:
        from toolkit.synth.shapes import SHAPES

        cats = self.category_table()
        unknown = sorted(set(self.objects.category_weights) - set(cats))
        if unknown:
            raise UserError(f"synth objects.category_weights: unknown categories {unknown}; valid: {sorted(cats)}")
        for name, spec in cats.items():
            if spec.get("shape") not in SHAPES:
                raise UserError(f"synth category {name!r}: unknown shape {spec.get('shape')!r}; valid: {sorted(SHAPES)}")
            for key, lo_hi in spec.items():
                ok = (key == "shape" or (isinstance(lo_hi, (list, tuple)) and len(lo_hi) == 2
                      and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in lo_hi)
                      and 0 < lo_hi[0] <= lo_hi[1]))
                if not ok:
                    raise UserError(f"synth category {name!r}: {key} must be [low, high] with 0 < low <= high, got {lo_hi!r}")
        bad = sorted(set(self.objects.pattern_weights) - {"plain", "label", "stripes", "two_tone"})
        pw = [float(w) for w in self.objects.pattern_weights.values()]
        if bad or not pw or min(pw) < 0 or sum(pw) <= 0:
            raise UserError(f"synth objects.pattern_weights: need non-negative weights with a positive sum "
                            f"over plain, label, stripes, two_tone (unknown: {bad})")
        weights = [float(w) for w in self.objects.category_weights.values()]
        if not weights or min(weights) < 0 or sum(weights) <= 0:
            raise UserError("synth objects.category_weights: need non-negative weights with a positive sum")

    def category_table(self) -> dict[str, dict]:
        """DEFAULT_CATEGORIES and HARD_CATEGORIES merged with ``objects.categories`` overrides
        (per key)."""
        out = {k: dict(v) for k, v in {**DEFAULT_CATEGORIES, **HARD_CATEGORIES}.items()}
        for name, spec in (self.objects.categories or {}).items():
            out.setdefault(name, {}).update(spec or {})
        return out
