"""Figures and report writers. matplotlib is imported only inside this package."""
