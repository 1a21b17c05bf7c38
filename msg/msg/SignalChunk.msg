# Every per-sample channel of the simulation over a run of consecutive samples, at the full
# sample rate. A solver chunk is split over several messages when it is longer than
# node.signal_max_samples, so that one message stays well under 64 KiB.
# Continuity: first_sample_index of a message = first_sample_index + sample count of the previous.
# Displacements are positive downwards and include the static deflection.

std_msgs/Header header     # stamp = time of the first sample; frame_id = the node's rail frame
uint64 chunk_index         # solver chunk this message belongs to (0, 1, 2, ...)
uint32 wheelset            # 1 = the leading wheelset (vehicle.wheelsets > 1: one message stream per wheelset)
uint64 first_sample_index  # index of the first sample since the start of the simulation
float64 sample_rate        # [Hz]
float64 speed              # [m/s] wheelset speed at the first sample
float64 acceleration       # [m/s^2] speed change per second over these samples
float64 position           # [m] this wheelset's position along the track at the first sample (a sleeper at 0)

float64[] contact_force          # [N] wheel/rail contact force Q
float64[] wheel_displacement     # [m] wheel centre z
float64[] rail_displacement      # [m] rail at the contact point w
float64[] deflection             # [m] Hertz deflection z - w + (r - R0); negative out of contact
uint8[] in_contact               # 1 while wheel and rail touch, 0 during loss of contact
float64[] axle_box_acceleration  # [m/s^2] axle-box vertical acceleration (positive downwards, no gravity)

# Ground truth, per sample:
float64[] wheel_angle            # [rad] rolled angle of the wheel within its revolution, 0 .. 2 pi
uint8[] revolution_pulse         # 1 at the first sample of each wheel revolution (once-per-revolution index), else 0
float64[] wheel_irregularity     # [m] wheel radius deviation at the contact, through the contact filter
float64[] rail_irregularity      # [m] rail surface height at the contact, through the contact filter
uint16[] wheel_defect            # 1 + index of the wheel flat in contact, 0 for none
uint16[] rail_defect             # 1 + index of the rail defect in contact, 0 for none
