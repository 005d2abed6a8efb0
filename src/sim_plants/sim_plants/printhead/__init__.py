"""Inkjet printhead positioning system of Spiegel (2021) Ch. 5: a PWA (switched-gain PD) closed
loop with a non-minimum-phase control model, learned with ILILC and PWA stable inversion."""
