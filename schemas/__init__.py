"""Declared schemas, message definitions and topic profiles (data only, installed as huron_data._schemas)."""
