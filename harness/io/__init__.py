"""Files the harness reads and writes below both the adapters and the reports: EXR images."""
