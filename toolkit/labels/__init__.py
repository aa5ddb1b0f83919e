"""Label converters: Cornell scenes -> Ultralytics datasets (edge/corner OBBs, object boxes, grasp
OBBs), plus review formats (overlays, CVAT XML, DOTA).

Modules: :mod:`.edges` (outline features), :mod:`.grasps` (the grasp <-> OBB label rule),
:mod:`.objects` (household class map and boxes), :mod:`.dataset` (layout, manifest, workers),
:mod:`.review` (overlays, CVAT round trip, DOTA).
"""
