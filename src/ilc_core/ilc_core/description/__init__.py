"""Plant description files: a user's SISO plant channel in YAML, checked key by key (docs/your_machine.md)."""

from ilc_core.description.schema import DescriptionError, PlantDescription, dump_description, load_description

__all__ = ["DescriptionError", "PlantDescription", "dump_description", "load_description"]
