# The wheel's flats and measured profile (its harmonics come with PolygonalDefect), replacing
# the previous ones; cross-faded in over 50 ms at the next chunk. The rolled arc s starts at 0
# at t = 0 (the contact point then) and grows in the rolling direction.
#
# Flat k: length flat_lengths[k] [m], depth flat_depths[k] [m], starting at arc flat_starts[k]
# [m] in [0, circumference), shape flat_shapes[k]: SHAPE_ROUNDED (cosine dip of the radius) or
# SHAPE_NEW (a chord; the wheel pivots on its edges; depth 0 = the chord's sagitta).
# A measured profile: profile_angles [rad] with profile_deviations (r - R0) [m], interpolated
# linearly in angle (empty: none).

uint8 SHAPE_ROUNDED = 0
uint8 SHAPE_NEW = 1

float64[] flat_lengths
float64[] flat_depths
float64[] flat_starts
uint8[] flat_shapes
float64[] profile_angles
float64[] profile_deviations
