# Ground truth: a discrete defect (a wheel flat or a rail defect) entered the contact.

std_msgs/Header header   # stamp = the time of the sample at which it entered (the time base of every stamp)
uint32 wheelset          # 1 = the leading wheelset
string kind              # rounded_flat, new_flat, joint, weld, squat or bump
uint32 id                # index of the defect in its list (WheelDefect flats, RailIrregularity defects)
float64 position         # [m] track position of the contact
float64 wheel_angle      # [rad] rolled angle of the wheel within its revolution, 0 .. 2 pi
int64 revolution         # wheel revolutions completed since t = 0
