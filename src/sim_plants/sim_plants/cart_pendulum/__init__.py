"""Cart and pendulum under full-state feedback (Spiegel Ch. 4): an NMP, relative-degree-2,
time-varying nonlinear plant for series ILC."""
