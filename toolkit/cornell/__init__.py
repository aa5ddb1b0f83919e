"""The Cornell Grasping Dataset: reading its layout (:mod:`.reader`), splits (:mod:`.splits`)
and whole-dataset checks (:mod:`.validate`).

    from toolkit.cornell import CornellDataset
    ds = CornellDataset("data/cornell")
    scene = ds.scene("pcd0100")
    scene.rgb(), scene.depth(), scene.positives()
"""

from toolkit.cornell.reader import (
    IMAGE_H,
    IMAGE_W,
    CornellCloud,
    CornellDataset,
    ObjectInfo,
    PcdHeader,
    RectFile,
    Scene,
    SceneFiles,
    format_pcd_ascii,
    image_number,
    normalise_image_id,
    parse_background_mapping,
    parse_pcd_ascii,
    parse_pcd_header,
    parse_rects,
    parse_z_txt,
    read_cornell_cloud,
    read_depth,
    read_pcd_header,
    read_rects,
    read_rgb,
)

__all__ = [
    "IMAGE_H",
    "IMAGE_W",
    "CornellCloud",
    "CornellDataset",
    "ObjectInfo",
    "PcdHeader",
    "RectFile",
    "Scene",
    "SceneFiles",
    "format_pcd_ascii",
    "image_number",
    "normalise_image_id",
    "parse_background_mapping",
    "parse_pcd_ascii",
    "parse_pcd_header",
    "parse_rects",
    "parse_z_txt",
    "read_cornell_cloud",
    "read_depth",
    "read_pcd_header",
    "read_rects",
    "read_rgb",
]
