"""Drop-on-demand inkjet channel (Khalate et al., seed 000): model, polytope, DoD simulation."""
