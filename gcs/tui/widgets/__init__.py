"""Widgets of the spray-gcs terminal UI, one idea per module."""
