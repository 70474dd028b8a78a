"""Test-suite settings: hypothesis runs derandomized with no deadline (CI timing varies)."""

from hypothesis import settings

settings.register_profile("ci", deadline=None, derandomize=True, max_examples=60)
settings.load_profile("ci")
