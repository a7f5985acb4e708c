"""Building blocks of FDN, one concept per module."""
