"""The ``furnace`` command line: the top layer, wiring settings, the harness and the reports."""
