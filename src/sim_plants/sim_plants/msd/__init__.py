"""Piecewise cubic-spring mass-spring-damper of Spiegel Ch. 3: Newton ILC of a hybrid
(piecewise-defined) nonlinear plant through its closed-form representation."""
