# grasptk convert edges: thresholds (toolkit.labels.dataset.ConvertConfig).
# Precedence: dataclass defaults < this file (or --config) < --set key.sub=value.
segment:                    # toolkit.segment.SegmentConfig
  sources: [background, depth, cloud, rgb]   # tried in this order; absent ones are skipped
  min_height_m: 0.005       # above the fitted table surface by at least this -> object (object-wise CV, sample + synthetic)
  low_height_m: 0.0025      # weak depth evidence: object where the colour also differs weakly
  noise_k: 3.0              # height thresholds >= noise_k * robust sigma of the table fit
  max_height_m: 0.5
  fit_stride_px: 8
  fit_iters: 8
  fit_inlier_m: 0.005
  background_thresh: 18.0   # Lab distance to the empty scene (seeds GrabCut)
  rgb_thresh: 22.0          # Lab distance to the fitted table colour
  rgb_weak_thresh: 11.0     # weak colour evidence (with low_height_m)
  cross_check_ratio: 4.0    # depth object this many times smaller than the colour one: speck or part
  lightness_weight: 0.5     # L counts half: soft shadows stay table
  min_table_lightness: 80.0 # colour distances measured as on a table at least this light (L*; a dim room)
  grabcut: true
  grabcut_iters: 3
  grabcut_margin_px: 20
  min_area_px: 60
  max_area_frac: 0.25
  border_margin_px: 2
  border_penalty: 0.05      # score factor for objects touching the border (kept, not dropped)
  centre_sigma_frac: 0.35
  merge_dist_px: 6
  open_px: 1
  close_px: 2
  max_hole_px: -1           # -1 fills every hole; N fills holes up to N px (keeps tape-roll openings)
  table_hole_min_px: 600    # a filled region this large showing the table in colour and depth is a hole again (strap loops; object-wise CV)
  table_hole_rim_max_m: 0.02  # ... within a low rim only (a strap); a glass's or cup's tall rim keeps its opening filled
  table_hole_rim_px: 8        # ... measured over this rim (a glass's inner wall is low for its first 4 px)
  fragment_close_px: 20       # a depth object in pieces (a clear glass the sensor sees through) is closed over its gaps
  fragment_min_pieces: 4      # ... when at least this many pieces join, scattered round the object the component choice kept
  fuse_rgb: true            # depth mask + touching colour candidates (thin parts, pale objects)
  grabcut_fused: true       # snap the fused mask to colour edges with GrabCut
  sure_height_m: 0.010      # depth seeds are probable foreground unless this high above the table
edges:                      # toolkit.labels.edges.EdgeConfig
  split_eps_px: 1.0         # RDP tolerance cutting the outline into straight pieces
  merge_angle_deg: 12.0     # neighbours closer in direction may merge ...
  merge_tol_px: 1.6         # ... if the union fits one line within this
  merge_skip_px: 6.0        # a bump this short between collinear pieces is merged with both
  min_edge_len_px: 16.0     # shorter straight pieces are not edges
  max_edge_rms_px: 0.9
  max_edge_sag_px: 0.6      # a stretch bowing at most this is straight ...
  min_edge_radius_px: 300.0 # ... one bowing more only if its implied radius is at least this
  edge_thickness_px: 8.0    # h of an edge box
  corner_size_px: 16.0      # side of a corner box
  corner_min_turn_deg: 25.0 # least turn between two edges that makes a corner
  curved_max_turn_deg: 135.0 # a bend between edges turning more (a round end) is no corner
  max_corner_span_px: 60.0  # longest outline stretch between two edges that is one corner
  sharp_turn_deg: 55.0      # single sharp vertex away from edges
  arc_check_max_len_px: 60.0
  arc_max_radius_px: 400.0
  arc_fit_rms_px: 0.45
  junction_turn_deg: 35.0   # concentrated turn where the outline leaves an edge end: a corner
  kink_merge_px: 6.0        # ... unless a corner lies this close already
  min_area_px: 30
  smooth_sigma_px: 0.0      # Gaussian smoothing of the mask before tracing (0 = none)
split:                      # default split when --split is not given
  val_fraction: 0.1
  test_fraction: 0.1
  seed: 0
images: link                # link (hard link, copy if impossible) | copy
contact_sheet_max: 48
thumb_px: 240
