"""Contact-consistent HOI reconstruction: the hand-trajectory solve (paper Sec. III-A)."""
