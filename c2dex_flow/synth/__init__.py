"""SynthHOI: a synthetic hand–object benchmark written in the upstream tools' real formats."""
