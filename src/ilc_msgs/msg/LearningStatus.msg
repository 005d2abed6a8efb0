# What the learner concluded from one trial.

uint8 STATE_LEARNING=0      # updating normally
uint8 STATE_CONVERGED=1     # error no longer falls by more than the convergence tolerance
uint8 STATE_DIVERGING=2     # error grew for several trials; the best feedforward is in force
uint8 STATE_HELD=3          # learning paused (~/hold service) or the last update failed

std_msgs/Header header      # stamp: when the update finished
string plant                # plant name
int64 trial                 # index of the trial that was just processed
string law                  # learning law in use
float64 error_rms           # [output units] RMS of e = r - y over the trial
float64 error_max           # [output units] max |e| over the trial
float64 nrmse               # RMS(e) / max|r| (Spiegel 4.59 / 5.86; ilc_core.metrics), dimensionless
float64 update_seconds      # [s] wall time of the law update
uint8 state                 # one of STATE_*
string message              # human-readable reason (e.g. why a trial was rejected)
