"""The huron-data test suite; its subpackages mirror the packages of huron_data."""
