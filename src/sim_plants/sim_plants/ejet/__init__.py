"""E-jet printing (Spiegel 2021, Ch. 2): physics-based hybrid truth simulator, PWA
droplet-volume model, identification routines, closed-form hybrid control model and the
plant setup "ejet". Numbers live in params.yaml; see docs/ejet.md."""
