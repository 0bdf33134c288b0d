"""The estimators' working settings, each written once (plain numbers, no imports: the command line reads them
for its help without importing numpy). A model's card may name its own ``work_width``
(:func:`estimator.core.inference.card_work_width`); the shipped models use these."""

WORK_WIDTH = 160  # frames are downscaled to this width in pixels before cropping (and before the cues read them)
CROPS_PER_FRAME = 32  # the four-stage method's crops per frame
CLIP_LEVEL = 250  # an 8-bit sRGB value at or above this is clipped (the sun disc, the naive rule)
DEFAULT_CLICK_PX = 2.0  # a clicked shadow: one standard deviation of a careful click, per coordinate, in frame pixels
MAX_CLICK_PX = 100.0  # coarser than this a click says nothing of the sun (and its propagated width overflows)
