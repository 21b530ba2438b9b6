"""Risky environments, one class per module."""
