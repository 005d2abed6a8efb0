# One completed trial of a repeated task, published by a plant node at the trial boundary.
# reference, input and output have the same length N (samples k = 0 .. N-1, spacing sample_time).

std_msgs/Header header      # stamp: end of the trial; frame_id unused
string plant                # plant name, e.g. "printhead", "murd-x", "inkjet" (sim_plants registry)
int64 trial                 # index of this trial, 0-based (0 .. 2^31-1; int64 like feedforward_trial)
float64 sample_time         # [s] sample time T of reference, input and output
int64 feedforward_trial     # trial index of the Feedforward that was applied; -1 = the plant's initial input
bool stale                  # true if the Feedforward for this trial did not arrive within the timeout
float64[] reference         # r(k), output units (SI: m, m/s, ...), length N
float64[] input             # u(k) actually applied after saturation, input units (SI: V, m, V^2), length N
float64[] output            # y(k) measured, output units, length N
