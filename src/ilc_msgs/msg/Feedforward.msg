# The feedforward input a learner computed for one coming trial.

std_msgs/Header header      # stamp: when the update finished
string plant                # plant name this input is for (must match Trial.plant)
int64 trial                 # index of the trial this input is to be applied in (int64 like Trial.trial)
string law                  # learning law that produced it, e.g. "ililc", "adaptive-q", "none"
float64 sample_time         # [s] sample time of input
float64[] input             # u(k), input units (SI), length N of the plant's trial, already saturated
