"""The estimators' working settings, each written once (plain numbers, no imports: the command line reads them
for its help without importing numpy). A model's card may name its own ``work_width``
(:func:`estimator.core.inference.card_work_width`); the shipped models use these."""

WORK_WIDTH = 160  # frames are downscaled to this width in pixels before cropping (and before the cues read them)
CROPS_PER_FRAME = 32  # the four-stage method's crops per frame
CLIP_LEVEL = 250  # an 8-bit sRGB value at or above this is clipped (the sun disc, the naive rule)
