"""Robust actuation-pulse design for the inkjet channel (Khalate et al., seed 000).

Modules: h2 (H2 norms by Gramians, batched over a polytope; costs of finite waveforms), grid (masked
uncertainty grid), model (channel polytope in state space, scaling, balancing), era (Ho-Kalman
realisation), reference (surrogate y_ref), lmi_common (Lemma 1, Theorem 1), lmi_pdlf (Theorem 2),
quadratic (quadratic stability of the vertex polytope: Theorem 1's condition), analysis (fixed-filter
certificate of a returned waveform), fir (FIR with voltage bounds), waveform (pulse response,
truncation), design (orchestration and certificates), cache (on-disk results), request (the service API).
"""
