"""Metrics and protocols of the paper's evaluation."""
