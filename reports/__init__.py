"""Everything a person reads: console tables, JSON, JUnit XML, EXR images."""
