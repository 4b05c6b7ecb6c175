"""The live dashboard: operator and experimenter views of the bus in a local web page."""
