"""Controllers: one per file, built by name through ``registry.make_controller``."""
