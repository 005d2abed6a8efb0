"""The LTI NMP counter-example of Spiegel Appendix A (eq. A.3): prior-art laws meeting their
published conditions diverge; ILILC with stable inversion converges."""
