"""Learning laws on the common interface of ilc_core.law.Law."""
