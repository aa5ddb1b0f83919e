"""Drawing, in one place: rectangles and labels on images (:mod:`.draw`), contact sheets and
crops around content (:mod:`.sheet`), line charts (:mod:`.plots`) and HTML tables/pages
(:mod:`.html`). Everything draws with OpenCV (no matplotlib), so reports render fast.

Conventions: images are ``(H, W, 3)`` uint8 in the channel order the caller works in (colours
are given in that order too); rectangle corners are ``(4, 2)`` float pixel coordinates drawn
with 1/16 px precision; a rectangle's first edge (p0 -> p1, a grasp's closing direction) is
drawn thicker.
"""
