"""Rendering demos to clips and posters for the annotation app."""

#: Default frame size of clips (pixels, square): the annotator's player shows a clip about 640 px
#: wide at 1280 x 800, so clips of this size are shown 1:1 there instead of upscaled (192 px, the
#: size before, looked soft).
CLIP_SIZE = 640
