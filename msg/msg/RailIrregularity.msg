# The rail's surface irregularity along the track (x = 0 where the leading wheel touched at
# t = 0; positive = a bump), replacing the previous one; cross-faded in over 50 ms.
#
# Discrete defect k: defect_kinds[k] (KIND_JOINT: V-shaped dip, KIND_WELD: cosine dip,
# KIND_SQUAT: short cosine dip, KIND_BUMP), beginning at defect_positions[k] [m], depth (height
# of a bump) defect_depths[k] [m], length defect_lengths[k] [m].
# Random roughness j: roughness_spectra[j] ("iso3095", "german-low", "german-high"), seed
# roughness_seeds[j], level offset roughness_offsets_db[j] [dB].
# A measured profile: profile_positions [m] (strictly increasing) with profile_heights [m],
# zero outside its samples or repeated (profile_periodic).

uint8 KIND_JOINT = 0
uint8 KIND_WELD = 1
uint8 KIND_SQUAT = 2
uint8 KIND_BUMP = 3

uint8[] defect_kinds
float64[] defect_positions
float64[] defect_depths
float64[] defect_lengths
string[] roughness_spectra
uint64[] roughness_seeds
float64[] roughness_offsets_db
float64[] profile_positions
float64[] profile_heights
bool profile_periodic
