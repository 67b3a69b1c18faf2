"""Test-wide settings."""
from hypothesis import settings

# Property tests draw the same examples on every run (CI included): a failure is reproducible.
settings.register_profile("madrep", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("madrep")
