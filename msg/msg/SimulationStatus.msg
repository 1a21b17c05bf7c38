# Summary of the simulation, one message per solver chunk.

std_msgs/Header header       # stamp = time of the chunk's first sample
uint64 chunk_index           # 0, 1, 2, ... without gaps
float64 sim_time             # [s] simulated time at the end of the chunk
float64 speed                # [m/s] actual speed at the end of the chunk
float64 target_speed         # [m/s] commanded speed
float64 position             # [m] wheel position along the track at the end of the chunk

float64 window               # [s] length of the rolling window of the statistics below
float64 force_max            # [N] largest contact force in the window
float64 force_min            # [N] smallest contact force in the window
float64 force_effective      # [N] RMS of (Q - mean Q) in the window
float64 contact_loss_fraction  # fraction of the window's samples out of contact, 0..1

float64 real_time_factor     # simulated seconds per wall-clock second since the start
float64 solver_time          # [s] wall-clock time to solve this chunk
float64 chunk_budget         # [s] wall-clock time available per chunk (0 = as fast as possible)
uint64 overruns              # chunks finished after their deadline since the start
uint64 refused_inputs        # invalid speed_cmd / defect messages refused since the start
uint64 accepted_inputs       # valid speed_cmd / defect messages applied since the start
