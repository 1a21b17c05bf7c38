# Out-of-roundness of the wheel (paper eq 17, generalised to several harmonics):
#   r(theta) - R0 = sum_k amplitudes[k] * cos(orders[k] * theta + phases[k])
# theta is the rolled angle of the wheel. The three arrays have the same length (at least one
# entry); an amplitude of 0 everywhere is a round wheel. Applied at the next chunk boundary,
# with a short cross-fade from the previous profile.

uint32[] orders       # harmonic order n (waves around the circumference), 1 .. node.max_order
float64[] amplitudes  # [m] radial amplitude of each harmonic, 0 .. node.max_amplitude
float64[] phases      # [rad] phase of each harmonic, finite
float64 wheel_radius  # [m] nominal rolling radius R0; 0 keeps the configured radius
