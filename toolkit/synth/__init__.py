"""Synthetic scenes in the Cornell layout: the embedded default dataset and the test fixture.

``generate_dataset(out_dir, n_scenes, seed, config, workers)`` writes::

    out_dir/01/pcd0100r.png       640x480 RGB (table, one object, shading, cast shadow, noise)
    out_dir/01/pcd0100d.tiff      float32 range |p_mm| / 1000 (m) at pixels with a point, holes
                                  inpainted (cv2.inpaint, Navier-Stokes, radius 1)
    out_dir/01/pcd0100.txt        PCD v0.7 ASCII ``x y z rgb index``: millimetres in the CAMERA frame
                                  (x right, y down, z forward; Cornell's own clouds use a robot
                                  frame), object and table pixels that got a depth reading,
                                  index = row * 640 + col
    out_dir/01/pcd0100cpos.txt    positive rectangles, Cornell format (4 ``x y`` lines each, first
    out_dir/01/pcd0100cneg.txt    edge along the closing direction), CRLF line ends like Cornell
    out_dir/01/pcd0100mask.png    object mask (255 = object), truth the real dataset lacks
    out_dir/backgrounds/pcdb_0001.png + backgroundMapping.txt   the empty table of each session
    out_dir/z.txt                 ``0100 <object_id> <category> 01/pcd0100r.png``
    out_dir/synth.json            conventions, resolved config, object library and per scene:
                                  camera K and poses, object pose, silhouette, edges, corners
                                  (``curved`` flag), positives/negatives with their kind

Objects: 18 household-like categories over 15 parametric shape classes (boxes, lying and standing
cylinders, bottle, sphere, mug with handle, tape roll, triangular prism, L bracket, oval, pen,
spoon, convex and star-shaped blocks, rounded rectangle), random size, pose and colour, some
with a painted label, stripes or a second colour.

Folders hold up to 100 scenes (``01`` = pcd0100..pcd0199, ...). Scenes come in sessions of
``table.scenes_per_background`` sharing camera, table and light (and one background image);
objects appear in ``objects.scenes_per_object`` consecutive scenes so object-wise splits mean
something. Rendering ray-casts real 3D meshes (Open3D ``RaycastingScene``), so image, depth,
cloud and mask agree; the same seed gives the same bytes whatever ``workers`` is.

Modules: :mod:`.config` (all tunables), :mod:`.meshes` (numpy meshes), :mod:`.shapes` (object
library and grasp candidates), :mod:`.render` (camera, ray casting, shading, noise),
:mod:`.truth` (silhouette, edges/corners, rectangles), :mod:`.formats` (PCD/rect writers),
:mod:`.dataset` (sampling, scene pipeline, files), :mod:`.preview` (contact sheet).
"""

from toolkit.synth.config import SynthConfig

__all__ = ["SynthConfig", "generate_dataset", "load_truth", "read_mask", "render_scene"]


def __getattr__(name: str):
    """Lazy access to the pipeline (numpy, OpenCV, shapely load on first use, so importing the
    config, e.g. for ``grasptk --help``, stays cheap)."""
    if name in ("generate_dataset", "load_truth", "read_mask", "render_scene"):
        from toolkit.synth import dataset

        return getattr(dataset, name)
    raise AttributeError(f"module 'toolkit.synth' has no attribute {name!r}")
