"""The huron-data dataset format: declared schemas, episode writer, dataset reader, validation."""
