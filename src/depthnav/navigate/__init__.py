"""Closed-loop navigation: barrel forests, local planners and the benchmark that compares them."""
